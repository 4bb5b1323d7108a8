"""Bad input gets a ValueError naming the field and the value."""

import numpy as np
import pytest

from depi.forecast import forecast
from depi.models import get_model
from depi.problem import Observations, Problem
from depi.sampler import SamplerSettings, init_state, sample
from depi.twin import make_twin

L96 = get_model("lorenz96")


def obs(D=6, m=4):
    mask = np.zeros((m + 1, D), bool)
    mask[::2, 0] = True
    return Observations(np.where(mask, 1.0, np.nan), mask, 0.05)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(y=np.ones(5), mask=np.ones(5, bool), dt=0.1), r"y: .*shape"),
        (dict(y=np.ones((5, 4)), mask=np.ones((5, 3), bool), dt=0.1), r"mask: .*shape"),
        (dict(y=np.ones((5, 4)), mask=np.zeros((5, 4), bool), dt=0.1), r"mask: no observations"),
        (dict(y=np.full((5, 4), np.nan), mask=np.ones((5, 4), bool), dt=0.1), r"y: .*y\[0, 0\] = nan"),
        (dict(y=np.full((5, 4), np.inf), mask=np.eye(5, 4, dtype=bool), dt=0.1), r"y: .*inf"),
        (dict(y=np.ones((5, 4)), mask=np.ones((5, 4), bool), dt=0.0), r"dt: .*0\.0"),
    ],
)
def test_bad_observations(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Observations(**kwargs)


def test_nan_allowed_where_masked_out():
    y = np.full((5, 4), np.nan)
    y[0, 0] = 1.0
    mask = np.zeros((5, 4), bool)
    mask[0, 0] = True
    assert Observations(y, mask, 0.1).mask.sum() == 1


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(Rm=0.0), r"Rm: .*0\.0"),
        (dict(Rm=-1), r"Rm: .*-1"),
        (dict(Rf=0), r"Rf: .*0"),
        (dict(Rf=float("nan")), r"Rf: .*nan"),
        (dict(measurement="cauchy"), r"measurement: .*'cauchy'"),
        (dict(bounds=((5.0, 1.0),)), r"bounds.f: .*\(5\.0, 1\.0\)"),
        (dict(bounds=((0.0, 1.0), (0.0, 1.0))), r"bounds: .*2 bounds"),
    ],
)
def test_bad_problem(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Problem(L96, obs(), **kwargs)


def test_D_too_small():
    with pytest.raises(ValueError, match=r"D: lorenz96 needs D >= 4, got 3"):
        Problem(L96, obs(D=3))
    with pytest.raises(ValueError, match=r"D: .*got 3"):
        make_twin(L96, 3, [8.0], observed=[0])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(beta0=0.0), r"beta0: .*0\.0"),
        (dict(beta0=1.5), r"beta0: .*1\.5"),
        (dict(anneal_sweeps=-1), r"anneal_sweeps: .*-1"),
        (dict(thin=0), r"thin: .*0"),
        (dict(target_accept=1.0), r"target_accept: .*1\.0"),
        (dict(initial_step=-0.1), r"initial_step: .*-0\.1"),
        (dict(kernel="nuts"), r"kernel: .*'nuts'"),
        (dict(burnin="long"), r"burnin: .*'long'"),
        (dict(relax_starts=0), r"relax_starts: .*0"),
        (dict(relax_transitions=-1), r"relax_transitions: .*-1"),
        (dict(hmc_leapfrog=0), r"hmc_leapfrog: .*0"),
        (dict(hmc_step=0.0), r"hmc_step: .*0\.0"),
        (dict(hmc_jitter=1.0), r"hmc_jitter: .*1\.0"),
        (dict(hmc_target_accept=0.0), r"hmc_target_accept: .*0\.0"),
    ],
)
def test_bad_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SamplerSettings(**kwargs)


def test_bad_state():
    problem = Problem(L96, obs())
    cfg = SamplerSettings(anneal_sweeps=2, settle_sweeps=2)
    state = init_state(problem, cfg, 0)
    state.params = np.array([25.0])
    with pytest.raises(ValueError, match=r"state.params.f: value 25.0 is outside its bounds \[0.0, 20.0\]"):
        sample(problem, cfg, state, 1)
    state = init_state(problem, cfg, 0)
    state.path = state.path[:-1]
    with pytest.raises(ValueError, match=r"state.path: must have shape \(5, 6\), got \(4, 6\)"):
        sample(problem, cfg, state, 1)
    with pytest.raises(ValueError, match=r"params.f: value -1.0 is outside"):
        problem.action(np.zeros((5, 6)), [-1.0])


def test_bad_twin_and_forecast_input():
    with pytest.raises(ValueError, match=r"observed: .*\[0, 20\]"):
        make_twin(L96, 20, [8.0], observed=[0, 20])
    with pytest.raises(ValueError, match=r"observed: no observed"):
        make_twin(L96, 20, [8.0], observed=[])
    with pytest.raises(ValueError, match=r"params: lorenz96 has 1 parameters, got \[8.0, 1.0\]"):
        make_twin(L96, 20, [8.0, 1.0])
    with pytest.raises(ValueError, match=r"end_params: need shape \(2, 1\)"):
        forecast(L96, np.zeros((2, 6)), np.zeros((2, 2)), 0.05, 3)
    with pytest.raises(ValueError, match=r"model: unknown model 'lorenz63'"):
        get_model("lorenz63")
