"""The HMC kernel's pieces against independent answers: the bordered band Cholesky factor
and its solves against dense NumPy, the Gauss-Newton Hessian against finite differences
of the exact gradient (exact for the linear model, close at a minimum for Lorenz96); the
number of leapfrog steps an integration time gives."""

import numpy as np
import pytest
from conftest import random_problem
from naive import dense_from_factor

from depi import gauss_newton
from depi.burnin import gauss_newton_factor
from depi.gauss_newton import solve, to_band
from depi.kernels import banded, hmc, laplace
from depi.kernels.common import Schedule
from depi.relax import relax
from depi.sampler import SamplerSettings, init_state, sample


@pytest.mark.parametrize("N, w, K", [(50, 7, 2), (30, 1, 1), (20, 19, 3)])
def test_bordered_band_cholesky_matches_dense(N, w, K):
    rng = np.random.default_rng(N + w + K)
    A = np.zeros((N + K, N + K))
    for i in range(N):
        for j in range(max(0, i - w), i + 1):
            A[i, j] = A[j, i] = rng.normal()
    A[:N, :N] += (2 * w + 5) * np.eye(N)
    A[N:, :N] = 0.2 * rng.normal(size=(K, N))
    A[:N, N:] = A[N:, :N].T
    A[N:, N:] = N * np.eye(K)
    band = np.array([[A[i, i - j] if j <= i else 0.0 for j in range(w + 1)] for i in range(N)])
    border = np.zeros((N + K, K))
    border[:N] = A[:N, N:]
    banded.bordered_cholesky(band, border, A[N:, N:].copy())
    L = np.linalg.cholesky(A)
    np.testing.assert_allclose(dense_from_factor(band, border), L, atol=1e-12)
    v = rng.normal(size=N + K)
    lower, upper = v.copy(), v.copy()
    banded.solve_lower(banded.columns(band), border, lower)
    banded.solve_upper(banded.rows_backward(band), border, upper)
    np.testing.assert_allclose(lower, np.linalg.solve(L, v), atol=1e-12)
    np.testing.assert_allclose(upper, np.linalg.solve(L.T, v), atol=1e-12)
    # A float32 band (a large mass matrix, depi.gauss_newton.mass_matrix): its layouts stay
    # float32 and the solves are those of the rounded factor, computed in float64.
    band32 = band.astype(np.float32)
    L32 = dense_from_factor(band32.astype(np.float64), border)
    assert not np.array_equal(L32, L)
    cols32, rowb32 = banded.columns(band32), banded.rows_backward(band32)
    assert cols32.values.dtype == rowb32.values.dtype == np.float32
    lower, upper = v.copy(), v.copy()
    banded.solve_lower(cols32, border, lower)
    banded.solve_upper(rowb32, border, upper)
    np.testing.assert_allclose(lower, np.linalg.solve(L32, v), atol=1e-12)
    np.testing.assert_allclose(upper, np.linalg.solve(L32.T, v), atol=1e-12)


@pytest.mark.parametrize("N, w, near, far, K", [(60, 12, 3, 9, 2), (40, 9, 0, 9, 1), (30, 8, 2, 8, 0), (25, 30, 5, 20, 2)])
def test_a_band_with_a_gap_solves_as_its_dense_factor(N, w, near, far, K):
    """A factor whose band offsets near + 1 .. far - 1 are zero (depi.gauss_newton.factor
    with drop): the layouts keep the other offsets alone, and the solves and L^T x are
    those of the dense factor with the gap's zeros; the border is made from that L_A."""
    rng = np.random.default_rng(N + w + near)
    band = 0.3 * rng.normal(size=(N, w + 1))
    band[:, 0] = 1.0 + rng.random(N)
    band[:, near + 1 : far] = 0.0
    for i in range(N):
        band[i, i + 1 :] = 0.0
    border = np.zeros((N + K, K))
    border[:N] = 0.2 * rng.normal(size=(N, K))
    A = dense_from_factor(band, np.zeros((N + K, K)))[:N, :N]
    H = np.zeros((N + K, N + K))
    H[:N, :N] = A @ A.T
    H[:N, N:] = border[:N]
    H[N:, :N] = border[:N].T
    H[N:, N:] = N * np.eye(K)
    banded.border_cholesky(band, border, H[N:, N:].copy())
    L = dense_from_factor(band, border)
    np.testing.assert_allclose(L @ L.T, H, atol=1e-10)  # one matrix, factored exactly
    cols, rowb = banded.columns(band), banded.rows_backward(band)
    assert (cols.near, cols.far) == (rowb.near, rowb.far) == (near, far)
    assert cols.values.shape == rowb.values.shape == (N, w + 1 - (far - near - 1))
    v = rng.normal(size=N + K)
    lower, upper, out = v.copy(), v.copy(), np.empty(N + K)
    banded.solve_lower(cols, border, lower)
    banded.solve_upper(rowb, border, upper)
    banded.times_upper(cols, border, v, out)
    np.testing.assert_allclose(lower, np.linalg.solve(L, v), atol=1e-10)
    np.testing.assert_allclose(upper, np.linalg.solve(L.T, v), atol=1e-10)
    np.testing.assert_allclose(out, L.T @ v, atol=1e-10)


def test_a_band_without_a_gap_keeps_every_offset():
    band = np.ones((10, 4))
    for layout in (banded.columns(band), banded.rows_backward(band)):
        assert (layout.near, layout.far) == (3, 4) and layout.values.shape == (10, 4)


def test_a_large_mass_matrix_keeps_its_band_in_float32(monkeypatch):
    band, border = np.ones((100, 5)), np.ones((102, 2))
    monkeypatch.setattr(banded, "FLOAT32_ENTRIES", 500)
    kept, kept_border = gauss_newton.mass_matrix(band, border)
    assert kept is band and kept_border is border
    monkeypatch.setattr(banded, "FLOAT32_ENTRIES", 499)
    rounded, kept_border = gauss_newton.mass_matrix(band, border)
    assert rounded.dtype == np.float32 and kept_border is border
    np.testing.assert_array_equal(rounded, band)


def test_not_positive_definite_is_an_error():
    band = np.array([[1.0, 0.0], [1.0, 2.0]])  # band[i, j] = A[i, i - j]: A = [[1, 2], [2, 1]], indefinite
    with pytest.raises(ValueError, match="not positive definite"):
        banded.band_cholesky(band)


def fd_hessian(problem, path, params, h=1e-5):
    """Central differences of depi's exact gradient (itself checked against finite
    differences of A0 in test_action.py)."""
    z0 = np.concatenate([path.ravel(), params])
    n = path.size

    def grad(z):
        _, gp, gk = problem.gradient(z[:n].reshape(path.shape), z[n:])
        return np.concatenate([gp.ravel(), gk])

    H = np.empty((z0.size, z0.size))
    for i in range(z0.size):
        e = np.zeros_like(z0)
        e[i] = h
        H[:, i] = (grad(z0 + e) - grad(z0 - e)) / (2 * h)
    return 0.5 * (H + H.T)


def gauss_newton_dense(problem, path, params):
    """The factored Gauss-Newton Hessian over z = (path.ravel(), params) (the band holds it
    in its own order of the components, depi.gauss_newton.to_band)."""
    band, border = gauss_newton_factor(problem, path, params)
    L = dense_from_factor(band, border)
    idx = to_band(problem)
    return (L @ L.T)[np.ix_(idx, idx)]


def test_gauss_newton_is_the_hessian_of_a_linear_model():
    """With D = 12 the band holds the components in another order than 0 .. D-1
    (band_order), so this checks that order too: the finite differences are over z in its
    natural order. ``solve`` takes and gives z in that order."""
    problem = random_problem("linear", 12, 6, 3, Rm=4.0, Rf=9.0)
    assert not np.array_equal(problem.target.order, np.arange(12))
    rng = np.random.default_rng(0)
    path, params = rng.normal(size=(7, 12)), np.array([0.3])
    H = fd_hessian(problem, path, params)
    np.testing.assert_allclose(gauss_newton_dense(problem, path, params), H, rtol=1e-6, atol=1e-6 * np.abs(H).max())
    v = rng.normal(size=H.shape[0])
    band, border = gauss_newton_factor(problem, path, params)
    np.testing.assert_allclose(solve(band, border, v, to_band(problem)), np.linalg.solve(H, v), rtol=1e-6,
                               atol=1e-6 * np.abs(np.linalg.solve(H, v)).max())  # fmt: skip


def test_band_order_narrows_a_cyclic_coupling_and_keeps_the_natural_order_otherwise():
    """Lorenz96's g_0 reads components D-2, D-1, 0, 1: in the natural order the band is
    2D - 1 wide, in the reverse Cuthill-McKee order D + 8; where that gains nothing (small
    D, the neuron model, whose F_V reads every component) the natural order stays."""
    from depi.kernels.banded import band_order
    from depi.models import lorenz96, nakl

    for D in (20, 40, 200):
        order, w = band_order(lorenz96.reads(D))
        assert w == D + 8 and sorted(order) == list(range(D))
        stencils = [np.unique(np.concatenate([[b], lorenz96.reads(D)[b]])) for b in range(D)]
        assert D + max(np.ptp(order[S]) for S in stencils) == w
    for reads in (lorenz96.reads(6), nakl.reads(4), np.arange(5)[:, None]):
        order, w = band_order(reads)
        D = reads.shape[0]
        assert np.array_equal(order, np.arange(D))
        assert w == (D if reads.shape[1] == 1 else 2 * D - 1)


def test_gauss_newton_is_close_to_the_hessian_at_a_lorenz96_minimum():
    """At a minimum the residuals g are small, and the neglected second-order term with them."""
    problem = random_problem("lorenz96", 6, 10, 4)
    rng = np.random.default_rng(1)
    r = relax(problem, rng.normal(0, 3, size=(11, 6)), np.array([8.0]), method="lbfgs", gtol=1e-6)
    H = fd_hessian(problem, r.path, r.params)
    G = gauss_newton_dense(problem, r.path, r.params)
    assert np.linalg.norm(G - H) / np.linalg.norm(H) < 0.02
    # Away from a minimum (large residuals) the two differ: the comparison has teeth.
    far = r.path + rng.normal(0, 1.0, size=r.path.shape)
    Hf = fd_hessian(problem, far, r.params)
    assert np.linalg.norm(gauss_newton_dense(problem, far, r.params) - Hf) / np.linalg.norm(Hf) > 0.02


def test_an_integration_time_takes_ceil_of_it_over_the_adapted_step():
    """hmc_trajectory T: a transition takes ceil(T / eps0) leapfrog steps for the current
    eps0. Without adaptation (eps0 = hmc_step throughout) the chain is bit for bit the one
    with that many fixed steps; with adaptation it is not, because the count follows eps0
    (and the seeding's tempered transitions keep hmc_leapfrog, the same in both)."""
    problem = random_problem("lorenz96", 8, 12, 3)
    common = dict(kernel="hmc", burnin="paper", anneal_sweeps=40, settle_sweeps=20, thin=3, trace_stride=7,
                  hmc_step=0.2)  # fmt: skip

    def chain(**kw):
        cfg = SamplerSettings(**{**common, **kw})
        state = init_state(problem, cfg, 5)
        return state, sample(problem, cfg, state, 300)

    for T, steps in ((1.6, 8), (1.61, 9), (0.05, 1)):
        (_, ta), (_, tb) = chain(hmc_warmup=0, hmc_trajectory=T), chain(hmc_warmup=0, hmc_leapfrog=steps)
        for name in vars(ta):
            np.testing.assert_array_equal(getattr(ta, name), getattr(tb, name), err_msg=f"T={T}: {name}")
    # Adapting: the count follows eps0, so no fixed count reproduces the chain.
    (a, ta), (_, tb) = chain(hmc_warmup=100, hmc_trajectory=1.6), chain(hmc_warmup=100, hmc_leapfrog=8)
    eps0 = float(a.kernels["hmc"].step[0])
    assert abs(eps0 - 0.2) > 0.01, eps0  # the warm-up moved the step
    assert not np.array_equal(ta.samples_path, tb.samples_path)
    steps = int(np.ceil(1.6 / eps0 - 1e-9))
    assert hmc.leapfrog_steps(8, 1.6, eps0) == steps and hmc.leapfrog_steps(8, 0.0, eps0) == 8
    assert hmc.leapfrog_steps(8, 2.4, 1e-9) == hmc.MAX_LEAPFROG == 1024  # a collapsed step: bounded work
    assert hmc.transition_seconds(SamplerSettings(**common, hmc_trajectory=1.6), 100, 8) == pytest.approx(
        8 * hmc.leapfrog_seconds(100, 8))
    # the Laplace moves: one conditional mode each, and one at the transition's start
    moves = SamplerSettings(**common, hmc_trajectory=1.6, hmc_param_moves=5)
    assert hmc.transition_seconds(moves, 100, 8) == pytest.approx(
        8 * hmc.leapfrog_seconds(100, 8) + 6 * laplace.mode_seconds(100, 8, hmc.leapfrog_seconds(100, 8)))
    assert laplace.mode_seconds(100, 8, 1e-3) > 2e-3


def test_warmup_metric_is_the_average_of_the_gauss_newton_hessians_at_its_states():
    """hmc_metric_states n: after the warm-up's transitions metric_points() names, the
    Gauss-Newton Hessian at the chain's state is added up; halfway through the warm-up
    the mass matrix becomes the factor of their average (checked densely against the
    Hessians at the states the chain had there), and it stays fixed from then on, through
    the recording; a run split at those very transitions is the same chain."""
    from depi.gauss_newton import gauss_newton_matrix
    from depi.schedule import metric_points

    problem = random_problem("lorenz96", 6, 12, 8)  # (a draw whose F lies away from its bound 0)
    cfg = SamplerSettings(kernel="hmc", burnin="relax", relax_starts=1, relax_ladder=3, relax_transitions=5,
                          hmc_warmup=40, hmc_trajectory=1.6, hmc_metric_states=3, thin=1)  # fmt: skip
    collect, refresh = metric_points(cfg)
    assert collect == (11, 14, 17) and refresh == 20
    state = init_state(problem, cfg, 3)
    at_minimum = None
    states = []
    for stop in (*collect, refresh, cfg.burnin_sweeps, 90):
        sample(problem, cfg, state, stop - state.sweep)
        k = state.kernels["hmc"]
        if stop == collect[0]:
            at_minimum = dense_from_factor(k.band, k.border)
        if stop in collect:
            states.append((state.path.copy(), state.params.copy()))
            assert k.metric_count[0] == len(states)
        if stop == refresh:
            mats = [gauss_newton_matrix(problem, p, q) for p, q in states]
            N = (problem.m + 1) * problem.D
            dense = []
            for band, border in mats:
                A = dense_from_factor(band, np.vstack([border[:N], np.zeros((problem.K, problem.K))]))
                A = np.tril(A) + np.tril(A, -1).T  # the stored lower band and border, symmetric
                A[N:, N:] = border[N:]
                dense.append(A)
            L = dense_from_factor(k.band, k.border)
            np.testing.assert_allclose(L @ L.T, np.mean(dense, axis=0), rtol=1e-10, atol=1e-10 * np.abs(dense[0]).max())
            assert k.metric_count[0] == 0 and k.metric_band.size == 0  # the sum is emptied
            assert np.abs(L - at_minimum).max() > 1e-3  # not the Hessian at the minimum any more
            fixed = L
        if stop > refresh:
            np.testing.assert_array_equal(dense_from_factor(k.band, k.border), fixed)
    whole = init_state(problem, cfg, 3)
    sample(problem, cfg, whole, 90)
    np.testing.assert_array_equal(whole.path, state.path)
    np.testing.assert_array_equal(whole.kernels["hmc"].band, state.kernels["hmc"].band)
    # A warm-up too short for n states takes one in each of its second quarter's transitions.
    assert metric_points(SamplerSettings(kernel="hmc", burnin="relax", hmc_warmup=8, hmc_metric_states=20)) == ((3, 4), 4)
    assert metric_points(SamplerSettings(kernel="hmc", burnin="relax", hmc_warmup=3, hmc_metric_states=20)) == ((), None)
    assert metric_points(SamplerSettings(kernel="hmc", burnin="relax", hmc_warmup=40, hmc_metric_states=0)) == ((), None)
    with pytest.raises(ValueError, match="hmc_metric_states: must be an integer >= 0"):
        SamplerSettings(kernel="hmc", hmc_metric_states=-1)


def test_dual_averaging_is_stans_rule():
    """hmc_adaptation dual-averaging: after each transition the compiled hmc_adapt moves eps0
    as Stan's stepsize adaptation does (Hoffman & Gelman 2014, Algorithm 5; written out here
    in plain Python) for any sequence of acceptance probabilities; end_adaptation takes the
    averaged step, restart_adaptation starts again from it with mu = log(10 eps); a phase
    that does not adapt leaves the state alone, and the windowed rule keeps its counter."""
    problem = random_problem("lorenz96", 6, 10, 4)
    k = problem.model.kernels
    state = hmc.init(problem, SamplerSettings(kernel="hmc", hmc_step=0.3))
    dual = Schedule(0, 1.0, 0, True, 20, 1.0, 0.8, True)
    alphas = np.random.default_rng(3).uniform(size=300)
    alphas[::7], alphas[::5] = 0.0, 1.0

    def stan(eps, alphas, delta=0.8, gamma=0.05, t0=10.0, kappa=0.75):
        mu, h, xbar, out = np.log(10 * eps), 0.0, 0.0, []
        for t, a in enumerate(alphas, 1):
            h = (1 - 1 / (t + t0)) * h + (delta - a) / (t + t0)
            x = mu - np.sqrt(t) / gamma * h
            xbar = t**-kappa * x + (1 - t**-kappa) * xbar
            out.append(np.exp(x))
        return np.array(out), np.exp(xbar)

    steps, averaged = stan(0.3, alphas)
    for t, a in enumerate(alphas):
        k.hmc_adapt(state, dual, t, a > 0.5, a, np.inf)
        assert state.step[0] == pytest.approx(steps[t], rel=1e-12), t
    assert state.dual[0] == 300 and state.accepted[0] == 0
    assert steps.min() < 0.5 * averaged < 2 * averaged < steps.max()  # the iterates swing about the average
    assert hmc.end_adaptation(state).step[0] == pytest.approx(averaged, rel=1e-12)
    restarted = hmc.restart_adaptation(state)
    assert restarted.step[0] == pytest.approx(averaged, rel=1e-12) and not restarted.dual.any()
    steps2, _ = stan(averaged, alphas[:20])
    for t, a in enumerate(alphas[:20]):
        k.hmc_adapt(restarted, dual, t, a > 0.5, a, np.inf)
    assert restarted.step[0] == pytest.approx(steps2[-1], rel=1e-12)
    # Not adapting: nothing moves. The windowed rule: eps0 moves only every adapt_every.
    frozen = hmc.init(problem, SamplerSettings(kernel="hmc", hmc_step=0.3))
    k.hmc_adapt(frozen, dual._replace(adapt=False), 0, True, 1.0, np.inf)
    assert frozen.step[0] == 0.3 and not frozen.dual.any()
    windows = dual._replace(dual_averaging=False)
    for t in range(19):
        k.hmc_adapt(frozen, windows, t, True, 1.0, np.inf)
    assert frozen.step[0] == 0.3 and frozen.accepted[0] == 19 and not frozen.dual.any()
    k.hmc_adapt(frozen, windows, 19, True, 1.0, np.inf)
    assert frozen.step[0] == pytest.approx(0.3 * np.exp(1.0 * (1.0 - 0.8))) and frozen.accepted[0] == 0
    assert hmc.end_adaptation(frozen).step[0] == frozen.step[0]  # nothing to average


def test_the_recording_takes_dual_averagings_averaged_step():
    """In a chain, the warm-up's last transition leaves eps0 = exp(x-bar) for the recording
    (where the remade mass matrix restarts it, from the average so far), and a chain split
    at the warm-up's end is the same chain."""
    problem = random_problem("lorenz96", 6, 10, 4)
    cfg = SamplerSettings(kernel="hmc", burnin="relax", relax_starts=2, hmc_warmup=40, hmc_trajectory=1.6,
                          hmc_metric_states=3, hmc_adaptation="dual-averaging", thin=1)  # fmt: skip
    state = init_state(problem, cfg, 2)
    sample(problem, cfg, state, 39)
    dual = state.kernels["hmc"].dual.copy()
    assert dual[0] == 19  # restarted at the refresh after transition 20 (metric_points: 20)
    sample(problem, cfg, state, 1)
    after = state.kernels["hmc"]
    assert after.step[0] == pytest.approx(np.exp(after.dual[2]), rel=1e-12) and after.dual[0] == dual[0] + 1
    whole = init_state(problem, cfg, 2)
    sample(problem, cfg, whole, 60)
    sample(problem, cfg, state, 20)
    np.testing.assert_array_equal(whole.path, state.path)
    assert whole.kernels["hmc"].step[0] == state.kernels["hmc"].step[0]


def test_stans_initial_step_heuristic_doubles_or_halves_to_the_crossing():
    """hmc_find_step (dual averaging's start): from a step far too small it doubles, from one
    far too large it halves, to within a factor 2 of where one leapfrog step's acceptance
    crosses 0.8 (here both searches end within a factor 8 of each other); the chain's point
    is not moved, and with hmc_adaptation: windows nothing happens."""
    problem = random_problem("lorenz96", 6, 10, 4)
    rng = np.random.default_rng(1)
    r = relax(problem, rng.normal(0, 3, size=(11, 6)), np.array([8.0]), method="lbfgs", gtol=1e-6)
    band, border = gauss_newton_factor(problem, r.path, r.params)
    dual = SamplerSettings(kernel="hmc", hmc_adaptation="dual-averaging")
    found = []
    for eps in (1e-4, 1e3):
        state = hmc.init(problem, dual)._replace(step=np.array([eps]), band=band, border=border)
        path, params = r.path.copy(), r.params.copy()
        hmc.find_step(problem, dual, path, params, state, np.random.default_rng(2), problem.m + 1)
        np.testing.assert_array_equal(path, r.path)
        np.testing.assert_array_equal(params, r.params)
        k = np.log2(state.step[0] / eps)
        assert k == np.round(k) and (k >= 1 if eps < 1 else k <= -1), (eps, state.step[0])
        found.append(state.step[0])
    assert found[1] / 8 <= found[0] <= found[1] * 8, found
    windows = hmc.init(problem, SamplerSettings(kernel="hmc"))._replace(band=band, border=border)
    hmc.find_step(problem, SamplerSettings(kernel="hmc"), r.path, r.params, windows, np.random.default_rng(2), 11)
    assert windows.step[0] == 0.2
