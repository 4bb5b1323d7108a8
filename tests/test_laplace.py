"""The parameters' Laplace move (``hmc_param_moves``, depi.kernels.laplace): its
conditional mode and factor against NumPy, and the settings it refuses. That the moves
keep the posterior is tested with the chains: the exactly Gaussian posterior
(test_gaussian_posterior.py), Metropolis on a non-Gaussian one (test_kernel_agreement.py)
and chunked runs (test_chunks.py)."""

import dataclasses

import numpy as np
import pytest
from conftest import random_problem

from depi.burnin import gauss_newton_factor
from depi.gauss_newton import gauss_newton_matrix, to_band
from depi.kernels import banded, hmc, laplace
from depi.models import get_model
from depi.models.nakl import TRUE_PARAMS
from depi.problem import Observations, Problem
from depi.relax import relax
from depi.sampler import SamplerSettings


def work(problem: Problem):
    m1, D = problem.m + 1, problem.D
    N, w = m1 * D, problem.band[1]
    arrays = (np.empty((m1, D)), np.empty((m1 - 1, D)), np.empty((m1, D)), np.empty((m1, D)), np.empty(N))
    return np.empty((m1, D)), np.empty((N, w + 1)), arrays


def mode(problem, ref, params):
    x, band, arrays = work(problem)
    ok, logdet, a = problem.model.kernels.conditional_mode(ref, np.asarray(params, float), problem.target, x, band,
                                                           arrays)  # fmt: skip
    return ok, x, band, logdet, a


@pytest.fixture(scope="module")
def lorenz():
    """A Lorentzian Lorenz96 problem (the path's Hessian depends on the path), its
    minimum, and a reference path off it."""
    problem = random_problem("lorenz96", 6, 10, 3, measurement="lorentzian", Rf=50.0, frac=0.6)
    rng = np.random.default_rng(0)
    start = rng.normal(0.0, 3.0, (problem.m + 1, problem.D))
    r = relax(problem, start, [8.0], method="gn", gtol=1e-6)
    return problem, r, r.path + 0.05 * rng.standard_normal(r.path.shape)


def test_conditional_mode_is_the_paths_minimum_given_the_parameters(lorenz):
    problem, r, ref = lorenz
    p = r.params * 1.02
    ok, x, band, logdet, a = mode(problem, ref, p)
    assert ok
    a0, gpath, _ = problem.gradient(x, p)
    assert a == pytest.approx(a0, rel=1e-12)
    assert a0 < problem.action(ref, p)
    # the path's gradient vanishes there, in the metric of the Hessian (the Newton decrement)
    H = dense_path_hessian(problem, x, p)
    decrement = 0.5 * gpath.ravel() @ np.linalg.solve(H, gpath.ravel())
    assert decrement < laplace.DECREMENT
    # and the Gauss-Newton step from there lowers A0 by no more than about that (the
    # Lorentzian's curvature is not the Gauss-Newton one, hence the factor)
    step = np.linalg.solve(H, gpath.ravel()).reshape(x.shape)
    assert problem.action(x - step, p) >= a0 - 10 * laplace.DECREMENT


def test_the_factor_and_log_determinant_are_those_of_the_paths_gauss_newton_hessian(lorenz):
    problem, r, ref = lorenz
    p = r.params * 0.97
    ok, x, band, logdet, _ = mode(problem, ref, p)
    assert ok
    H = dense_path_hessian(problem, x, p)
    sign, expected = np.linalg.slogdet(H)
    assert sign == 1.0 and logdet == pytest.approx(0.5 * expected, rel=1e-12, abs=1e-9)
    N = H.shape[0]
    L = np.zeros((N, N))
    for i in range(N):
        for d in range(band.shape[1]):
            if i - d >= 0:
                L[i, i - d] = band[i, d]
    idx = to_band(problem)[:N]
    np.testing.assert_allclose((L @ L.T)[np.ix_(idx, idx)], H, rtol=1e-10, atol=1e-10 * np.abs(H).max())


def test_the_mode_is_a_function_of_the_parameters_alone(lorenz):
    """The move is exact only if xhat(p) and L(p) do not depend on where the chain is:
    the same reference gives the same bits, and the parameters change the result."""
    problem, r, ref = lorenz
    p = r.params * 1.01
    first, again = mode(problem, ref, p), mode(problem, ref.copy(), p.copy())
    for a, b in zip(first[1:], again[1:]):
        np.testing.assert_array_equal(a, b)
    other = mode(problem, ref, r.params * 0.99)
    assert np.abs(other[1] - first[1]).max() > 1e-6



@pytest.mark.parametrize("model", ["lorenz96", "nakl"])
def test_the_paths_band_and_gradient_are_the_full_builds_bit_for_bit(lorenz, model):
    """path_gauss_newton (the moves' Hessian, without the parameters' border, and the
    path's gradient in the same pass) sums the same terms in the same order as the full
    Gauss-Newton build and the action's gradient: the same bits."""
    if model == "lorenz96":
        problem, r, _ = lorenz
        path, params = r.path, r.params
    else:
        rng = np.random.default_rng(3)
        m = 30
        mask = np.zeros((m + 1, 4), bool)
        mask[:, 0] = True
        problem = Problem(get_model("nakl"), Observations(rng.normal(-60.0, 20.0, (m + 1, 4)), mask, 0.02), Rm=1.0,
                          Rf=[1e4, 1e8, 1e8, 1e8], measurement="gaussian", inputs=rng.normal(12.0, 10.0, (m + 1, 1)))  # fmt: skip
        path = np.column_stack([rng.uniform(-70, 30, m + 1), rng.uniform(0.05, 0.95, (m + 1, 3))])
        params = np.array(list(TRUE_PARAMS.values())) * rng.uniform(0.9, 1.1, problem.K)
    full, _ = gauss_newton_matrix(problem, path, params)
    params = np.asarray(params, float)
    band, gpath = np.full_like(full, np.nan), np.full_like(path, np.nan)
    Fc, g = np.empty_like(path), np.empty((problem.m, problem.D))
    a = problem.model.kernels.path_action(path, params, problem.target, Fc, g)
    problem.model.kernels.path_gauss_newton(path, params, problem.target, band, g, gpath)
    np.testing.assert_array_equal(band, full)
    assert np.count_nonzero(band[:, 1:]) > band.shape[0]  # the off-diagonals are there
    a0, expected, _ = problem.gradient(path, params)
    assert a == a0
    np.testing.assert_array_equal(gpath, expected)
def test_a_parameter_with_no_positive_definite_hessian_is_refused_not_raised():
    """A path the data and the model leave unconstrained (an unobserved component with
    no model weight on it cannot happen, so: a Hessian made indefinite by hand) makes
    the checked factorisation return False, and band_cholesky raise as before."""
    from depi.kernels.banded import band_cholesky, band_cholesky_checked

    band = np.array([[1.0, 0.0], [1.0, 2.0], [1.0, 3.0]])  # [[1, 2, 0], [2, 1, 3], [0, 3, 1]]: indefinite
    assert not band_cholesky_checked(band.copy())
    with pytest.raises(ValueError, match="not positive definite"):
        band_cholesky(band.copy())
    good = np.array([[4.0, 0.0], [5.0, 1.0], [6.0, 1.0]])
    a, b = good.copy(), good.copy()
    assert band_cholesky_checked(a)
    band_cholesky(b)
    np.testing.assert_array_equal(a, b)


def dense_path_hessian(problem, path, params):
    """The Gauss-Newton Hessian of A0 in the path, dense, in the path's natural order."""
    band, _ = gauss_newton_matrix(problem, path, params)
    N = band.shape[0]
    H = np.zeros((N, N))
    for i in range(N):
        for d in range(band.shape[1]):
            if i - d >= 0:
                H[i, i - d] = H[i - d, i] = band[i, d]
    idx = to_band(problem)[:N]
    return H[np.ix_(idx, idx)]


def test_settings_name_the_field():
    with pytest.raises(ValueError, match="hmc_param_moves"):
        SamplerSettings(hmc_param_moves=-1)
    with pytest.raises(ValueError, match="hmc_param_moves: the Laplace moves are kernel hmc's, not mala's"):
        SamplerSettings(kernel="mala", hmc_param_moves=2)
    with pytest.raises(ValueError, match="hmc_param_moves: the Laplace moves are kernel hmc's, not metropolis's"):
        SamplerSettings(kernel="metropolis", hmc_param_moves=2)


def test_a_window_past_the_data_is_refused_by_name():
    problem = random_problem("lorenz96", 6, 10, 3)
    mask = problem.obs.mask.copy()
    mask[-3:] = False
    y = np.where(mask, problem.obs.y, np.nan)
    tailed = dataclasses.replace(problem, obs=dataclasses.replace(problem.obs, y=y, mask=mask))
    settings = SamplerSettings(kernel="hmc", hmc_param_moves=1)
    with pytest.raises(ValueError, match="hmc_param_moves: the Laplace moves need observations up to the window's end"):
        hmc.init(tailed, settings)
    state = hmc.init(problem, settings)
    assert state.move_factor.shape == (1, 1) and state.move_tune.shape == (laplace.TUNE_SIZE,)
    assert hmc.init(problem, SamplerSettings(kernel="hmc")).move_factor.size == 0


def test_the_moves_run_adapt_in_the_warm_up_and_are_counted_while_recording(lorenz):
    """A chain with 2 moves per transition: the scale adapts over the warm-up's moves and is
    then fixed at their average; the factor is the Laplace marginal's at the first move
    (checked against the dense Gauss-Newton Hessian's Schur complement)."""
    from depi.sampler import init_state, sample

    problem, r, _ = lorenz
    settings = SamplerSettings(kernel="hmc", burnin="relax", relax_starts=1, relax_ladder=3, relax_transitions=0,
                               hmc_warmup=100, hmc_trajectory=0.9, hmc_adaptation="dual-averaging",
                               hmc_param_moves=2, thin=1)  # fmt: skip
    state = init_state(problem, settings, 5)
    state.path, state.params = r.path.copy(), r.params.copy()
    before = state.kernels["hmc"].move_factor.copy()
    sample(problem, settings, state, settings.burnin_sweeps + 40)
    k = state.kernels["hmc"]
    tune = k.move_tune
    assert tune[laplace.READY] == 1.0
    assert tune[laplace.MOVES] == 2 * 100  # the warm-up's moves only
    assert tune[laplace.TRIED] == 2 * 40 and 0 < tune[laplace.ACCEPTED] < tune[laplace.TRIED]
    # the recording's scale: the warm-up's averaged iterate, set at its first move
    assert tune[laplace.FINAL] == 1.0 and tune[laplace.LOG_SCALE] == tune[laplace.LOG_BAR]
    # the factor: made at the first move, at the start's parameters and their conditional
    # mode from the linear start (the mass matrix is fixed through this warm-up)
    assert np.all(before == 0.0)
    m1, D, K = problem.m + 1, problem.D, problem.K
    ref = np.empty((m1, D))
    problem.model.kernels.linear_start(r.params, k.centre, k.border, banded.rows_backward(k.band),
                                       problem.target.order, ref, np.empty(m1 * D))  # fmt: skip
    ok, x, _, _, _ = mode(problem, ref, r.params)
    assert ok
    band, border = gauss_newton_matrix(problem, x, r.params)
    N = m1 * D
    H = np.zeros((N + K, N + K))
    for i in range(N):
        for d in range(band.shape[1]):
            if i - d >= 0:
                H[i, i - d] = H[i - d, i] = band[i, d]
    H[:N, N:], H[N:, :N], H[N:, N:] = border[:N], border[:N].T, border[N:]
    S = H[N:, N:] - H[N:, :N] @ np.linalg.solve(H[:N, :N], H[:N, N:])
    np.testing.assert_allclose(k.move_factor @ k.move_factor.T, np.linalg.inv(S), rtol=1e-8)


def test_the_recorded_scale_is_the_warm_ups_weighted_average(lorenz):
    """adapt_proposal's average of log s against the recursion written out in NumPy; then
    the first non-adapting call fixes s to it, once."""
    problem, r, _ = lorenz
    band, border = gauss_newton_factor(problem, r.path, r.params)
    centre = np.concatenate([r.path.ravel(), r.params])[to_band(problem)]
    state = hmc.init(problem, SamplerSettings(kernel="hmc", hmc_param_moves=1))
    state = state._replace(band=band, border=border, centre=centre)
    tune = state.move_tune
    tune[laplace.LOG_SCALE], tune[laplace.READY], state.move_factor[:] = np.log(0.5), 1.0, 0.1
    log_s, bar = np.log(0.5), 0.0
    for t, alpha in enumerate(np.random.default_rng(4).uniform(0.0, 1.0, 120), 1):
        problem.model.kernels.adapt_proposal(state, alpha)
        log_s += (alpha - laplace.TARGET_ACCEPT) / np.sqrt(t)
        eta = t**-laplace.AVERAGE_DECAY
        bar = eta * log_s + (1 - eta) * bar
        assert tune[laplace.LOG_SCALE] == pytest.approx(log_s, rel=1e-12), t
        assert tune[laplace.LOG_BAR] == pytest.approx(bar, rel=1e-12), t
    assert tune[laplace.FINAL] == 0.0 and abs(bar - log_s) > 1e-3  # the average is not the last iterate
    for _ in range(2):
        problem.model.kernels.laplace_moves(r.path.copy(), r.params.copy(), state, problem.target, 1, False, True,
                                            np.random.default_rng(0), problem.band[1])  # fmt: skip
        assert tune[laplace.FINAL] == 1.0 and tune[laplace.LOG_SCALE] == pytest.approx(bar, rel=1e-12)
    assert tune[laplace.TRIED] == 2 and state.move_factor[0, 0] == 0.1  # the factor made before is kept


def test_the_summary_warns_where_the_moves_acceptance_is_far_from_its_target():
    from depi.diagnostics import ACCEPT_TOLERANCE, move_warnings

    assert move_warnings([0.23, 0.3, None]) == []  # None: no move recorded in that chain
    ok = laplace.TARGET_ACCEPT + 0.9 * ACCEPT_TOLERANCE
    assert move_warnings([0.2, ok]) == []
    (w,) = move_warnings([0.2, 0.02, 0.9])
    assert "chain(s) [1, 2]" in w and "[0.02, 0.9]" in w and "hmc_param_moves" in w


def test_where_the_laplace_marginal_is_not_positive_definite_the_factor_is_the_mass_matrixs(lorenz):
    """laplace_factor's fallback: with the path's true factor, F F^T = S^-1 (the Laplace
    marginal's, not the mass matrix's block); with a factor 1,000 times too small, W = L^-1 B
    is 1,000 times too large and S = C - W^T W negative, and F is the inverse transpose of
    the mass matrix's factor of its parameter block (made off the mode, so it differs)."""
    problem, r, off = lorenz
    band, border = gauss_newton_factor(problem, off, r.params)  # the mass matrix: off the mode (Lorentzian)
    state = hmc.init(problem, SamplerSettings(kernel="hmc", hmc_param_moves=1))._replace(band=band, border=border)
    N, K = (problem.m + 1) * problem.D, problem.K
    ok, x, L, _, _ = mode(problem, r.path, r.params)
    assert ok
    fallback = np.linalg.inv(np.tril(border[N : N + K, :K])).T
    F = np.zeros((K, K))
    problem.model.kernels.laplace_factor(x, r.params, state, problem.target, L, F)
    assert np.all(np.isfinite(F)) and not np.allclose(F, fallback, rtol=1e-3)
    problem.model.kernels.laplace_factor(x, r.params, state, problem.target, L * 1e-3, F)
    np.testing.assert_array_equal(F, fallback)
