"""The Gaussian-split integrator (``hmc_integrator: split``, depi.kernels.hmc.split_propose):
exact on a Gaussian whatever the step, second order about it, its step capped at the
integration time, and a trajectory leaving a parameter's bounds rejected. (That the
recorded chain samples the posterior: tests/test_gaussian_posterior.py and
tests/test_kernel_agreement.py; that a chunked run is the whole one: tests/test_chunks.py.)"""

import numpy as np
import pytest

from depi.burnin import flat
from depi.gauss_newton import gauss_newton_factor
from depi.kernels import banded
from depi.kernels.common import Leapfrog
from depi.kernels.hmc import init
from depi.models import get_model
from depi.problem import Observations, Problem
from depi.relax import relax
from depi.sampler import SamplerSettings, init_state, sample


def linear_problem(m=10, D=4, seed=11):
    """The exactly Gaussian posterior of tests/test_gaussian_posterior.py."""
    rng = np.random.default_rng(seed)
    mask = np.zeros((m + 1, D), bool)
    mask[::2, :] = True
    y = rng.normal(1.0, 1.0, size=(m + 1, D))
    return Problem(get_model("linear"), Observations(np.where(mask, y, np.nan), mask, 0.3), Rm=4.0, Rf=4.0,
                   measurement="gaussian")  # fmt: skip


def test_times_upper_is_the_transposed_factor_times_a_vector():
    rng = np.random.default_rng(0)
    N, w, K = 40, 6, 2
    band = rng.normal(size=(N, w + 1))
    band[:, 0] = 1.0 + rng.uniform(size=N)
    for i in range(w):
        band[i, i + 1 :] = 0.0
    border = rng.normal(size=(N + K, K))
    border[N:] = np.tril(border[N:]) + 3 * np.eye(K)
    L = np.zeros((N + K, N + K))
    for i in range(N):
        for j in range(min(w, i) + 1):
            L[i, i - j] = band[i, j]
    L[N:, :N] = border[:N].T
    L[N:, N:] = border[N:]
    x, out = rng.normal(size=N + K), np.empty(N + K)
    for b in (band, band.astype(np.float32)):
        banded.times_upper(banded.columns(b), border, x, out)
        Lb = L.copy()
        Lb[:N, :N] = np.tril(L[:N, :N]).astype(b.dtype)
        np.testing.assert_allclose(out, Lb.T @ x, rtol=1e-12, atol=1e-12)


def proposal(problem, centre_shift, eps, n, split, seed=3):
    """dH of one trajectory from the posterior's mode with a fixed momentum draw, the mass
    matrix the (exact) Hessian there, the centre the mode moved by ``centre_shift``."""
    r = relax(problem, np.zeros((problem.m + 1, problem.D)), np.zeros(problem.K), method="gn", gtol=1e-10)
    band, border = gauss_newton_factor(problem, r.path, r.params)
    centre = flat(problem, r.path, r.params) + centre_shift
    state = init(problem, SamplerSettings(kernel="hmc"))._replace(step=np.array([eps]), band=band, border=border,
                                                                  centre=centre)  # fmt: skip
    k = problem.model.kernels
    m1, D, K = problem.m + 1, problem.D, problem.K
    work = k.hmc_workspace(m1, D, K, problem.target.reads.shape[1], band, border)
    start = r.path + 0.3 * np.random.default_rng(seed).normal(size=r.path.shape)
    k.hmc_start(start, r.params.copy(), problem.target, work)
    a0 = work[14][0]
    inside, a1, kin0, kin1 = k.hmc_propose(state, problem.target, Leapfrog(n, 0.0, 0.0, split), np.random.default_rng(seed),
                                           work)  # fmt: skip
    assert inside
    return (a1 + 0.5 * kin1) - (a0 + 0.5 * kin0)


def test_split_is_exact_on_a_gaussian_where_the_leapfrog_is_not():
    """Centred at the mode of an exactly Gaussian posterior with its Hessian as the mass
    matrix, the split integrator's energy error is rounding at any step; the leapfrog's at
    the same step (past its stability limit 2 in the whitened coordinates) is not."""
    problem = linear_problem()
    for eps in (0.5, 1.5, 2.5):
        assert abs(proposal(problem, 0.0, eps, 4, True)) < 1e-8, eps
    assert abs(proposal(problem, 0.0, 2.5, 4, False)) > 1.0


def test_split_is_second_order_about_a_moved_centre():
    """With the centre off the mode, R = A0 - Q is linear and the integrator errs: the
    energy error over a fixed time falls as the square of the step (Strang splitting;
    a wrong sign in the kick would not converge at all)."""
    problem = linear_problem()
    shift = 0.2 * np.random.default_rng(5).normal(size=(problem.m + 1) * problem.D + problem.K)
    errs = [abs(proposal(problem, shift, 1.2 / n, n, True)) for n in (4, 8, 16)]
    assert errs[0] > 1e-4
    for a, b in zip(errs, errs[1:]):
        assert 3.0 < a / b < 5.0, errs


def test_split_chain_adapts_to_at_most_the_integration_time_and_accepts_all_on_a_gaussian():
    """On the exactly Gaussian posterior (the centre its mode, the mass matrix its
    Hessian) every split trajectory is accepted, so dual averaging would grow the step
    without bound: it stops at hmc_trajectory, and so does Stan's initial-step heuristic."""
    problem = linear_problem()
    cfg = SamplerSettings(kernel="hmc", burnin="relax", relax_starts=1, relax_ladder=3, relax_transitions=5,
                          hmc_warmup=200, hmc_trajectory=1.3, hmc_adaptation="dual-averaging",
                          hmc_integrator="split", thin=1)  # fmt: skip
    state = init_state(problem, cfg, 0)
    trace = sample(problem, cfg, state, cfg.burnin_sweeps + 300)
    assert state.kernels["hmc"].step[0] == 1.3
    moved = np.abs(np.diff(trace.samples_path, axis=0)).max(axis=(1, 2))
    assert len(moved) == 299 and (moved > 0).all()  # every recorded transition accepted


def test_a_split_trajectory_leaving_the_bounds_is_rejected():
    problem = linear_problem()
    r = relax(problem, np.zeros((problem.m + 1, problem.D)), np.zeros(problem.K), method="gn", gtol=1e-10)
    band, border = gauss_newton_factor(problem, r.path, r.params)
    k = problem.model.kernels
    state = init(problem, SamplerSettings(kernel="hmc"))._replace(step=np.array([1.0]), band=band, border=border,
                                                                  centre=flat(problem, r.path, r.params))  # fmt: skip
    tight = problem.target._replace(lo=r.params - 1e-9, hi=r.params + 1e-9)
    work = k.hmc_workspace(problem.m + 1, problem.D, problem.K, problem.target.reads.shape[1], band, border)
    k.hmc_start(r.path, r.params.copy(), tight, work)
    inside, *_ = k.hmc_propose(state, tight, Leapfrog(3, 0.0, 0.0, True), np.random.default_rng(1), work)
    assert not inside


def test_split_settings_are_checked_by_name():
    with pytest.raises(ValueError, match="hmc_integrator: must be one of"):
        SamplerSettings(kernel="hmc", hmc_integrator="verlet")
    with pytest.raises(ValueError, match="hmc_integrator: split needs an integration time, hmc_trajectory > 0; got "
                                         "hmc_trajectory 0.0"):  # fmt: skip
        SamplerSettings(kernel="hmc", hmc_integrator="split", hmc_trajectory=0.0)
