"""A short Lorenz96 twin run recovers the observed components and f."""

import numpy as np
from conftest import twin_settings

from depi.models import get_model
from depi.problem import Problem
from depi.sampler import SamplerSettings, init_state, sample
from depi.twin import make_twin


def test_short_twin_run_recovers_states_and_forcing():
    model = get_model("lorenz96")
    # The paper's setting on a shorter window (m = 40, 0 <= t <= 2) and a shorter schedule.
    twin = make_twin(model, 20, [8.17], **twin_settings(m=40, m_pred=0, sigma=0.353, seed=0))
    problem = Problem(model, twin.obs, Rm=8.0, Rf=100.0, measurement="gaussian")
    cfg = SamplerSettings(anneal_sweeps=20_000, settle_sweeps=5_000)
    state = init_state(problem, cfg, 0)
    trace = sample(problem, cfg, state, 45_000)
    mean = state.moments.mean[: 41 * 20].reshape(41, 20)
    err = mean - twin.truth
    rmse_obs = np.sqrt(np.mean(err[:, problem.observed] ** 2))
    rmse_unobs = np.sqrt(np.mean(err[:, ~problem.observed] ** 2))
    f_mean, f_sd = state.moments.mean[-1], state.moments.rms[-1]
    # The conditional mean is closer to the truth than the observations are (sigma = 0.353).
    assert rmse_obs < 0.25, rmse_obs
    assert rmse_unobs < 0.5, rmse_unobs
    assert abs(f_mean - 8.17) < 4 * f_sd, (f_mean, f_sd)
    assert 0.02 < f_sd < 0.5
    # Acceptance adapted towards 0.4 in every class.
    assert np.all(np.abs(trace.accept[-1] - 0.4) < 0.1), trace.accept[-1]
