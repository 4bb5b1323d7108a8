"""The unobserved tail of the window in model-error coordinates (depi.kernels.tail), and
the HMC kernel that samples it there: the coordinate map and its Jacobian against
independent NumPy, then the sampled posterior of a strongly nonlinear model against the
single-site Metropolis kernel in the state coordinates (the exactly Gaussian case is in
test_gaussian_posterior.py, ``hmc-*-tail``), and chunked runs bit-identical."""

import arviz as az
import numpy as np
import pytest
from chains import mcse, run_chains

from depi.kernels.tail import head_rows, head_target
from depi.models.userfile import load_model_file
from depi.problem import Observations, Problem
from depi.sampler import SamplerSettings, init_state, sample

Z = 4.0  # allowed deviation in Monte Carlo standard errors
CHAINS = 4

# dx_b/dt = p - x_b^3 + 0.5 x_{b-1} (cyclic): dF/dx varies with x^2, so with dt = 0.5 the
# tail's log-Jacobian L = sum log det(I - (dt/2) dF/dx) changes by about one unit per row
# across the posterior (a sampler that left it out would sample another distribution).
CUBIC = """
PARAMETERS = {"p": (-5.0, 5.0)}


def reads(D):
    import numpy as np
    b = np.arange(D)
    return np.stack([b, (b - 1) % D], axis=1).astype(np.int64)


def component(x, p, u, b, reads):
    return p[0] - x[b] ** 3 + 0.5 * x[reads[b, 1]]


def component_grad(x, p, u, b, reads, dx, dp):
    dx[0] = -3.0 * x[b] ** 2
    dx[1] = 0.5
    dp[0] = 1.0
"""
D, M, LAST_OBS, DT = 2, 8, 4, 0.5


def cubic_F(x, p):
    return p[0] - x**3 + 0.5 * np.roll(x, 1, -1)


def cubic_J(x):
    """dF/dx at x : (D,), by hand."""
    J = np.diag(-3.0 * x**2)
    for b in range(D):
        J[b, (b - 1) % D] += 0.5
    return J


@pytest.fixture(scope="module")
def cubic(tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "cubic.py"
    path.write_text(CUBIC)
    model = load_model_file(str(path))
    rng = np.random.default_rng(3)
    mask = np.zeros((M + 1, D), bool)
    mask[: LAST_OBS + 1 : 2, :] = True
    y = rng.normal(0.5, 0.7, size=(M + 1, D))
    obs = Observations(np.where(mask, y, np.nan), mask, DT)
    return Problem(model, obs, Rm=4.0, Rf=4.0, measurement="gaussian")


def test_head_rows_end_at_the_last_observation():
    mask = np.zeros((9, 3), bool)
    assert head_rows(mask) == 9  # no data at all: no tail
    mask[[0, 2, 5], 1] = True
    assert head_rows(mask) == 6
    mask[8, 0] = True
    assert head_rows(mask) == 9


def test_tail_solve_inverts_the_residuals_and_logdet_is_the_jacobian(cubic):
    """w = g(n) of a random path; re-solving rows n0 + 1 .. m from row n0 and w gives the
    path back; L is sum log det(I - dt/2 dF/dx) by NumPy; and the determinant of the map
    w -> path (finite differences) is exp(-L)."""
    k = cubic.model.kernels
    target = cubic.target
    rng = np.random.default_rng(0)
    path = rng.normal(0.3, 0.8, size=(M + 1, D))
    params = np.array([0.4])
    n0 = LAST_OBS
    ws = k.tail_workspace(D, 2, 1)
    w = np.empty((M - n0, D))
    k.tail_residuals(path, params, target, n0, w)
    g = path[1:] - path[:-1] - 0.5 * DT * (cubic_F(path[1:], params) + cubic_F(path[:-1], params))
    np.testing.assert_allclose(w, g[n0:], rtol=0, atol=1e-14)
    trial = path.copy()
    trial[n0 + 1 :] = 0.0
    L = k.tail_solve(trial, params, target, n0, w, ws)
    np.testing.assert_allclose(trial, path, rtol=0, atol=1e-12)
    expected = sum(np.linalg.slogdet(np.eye(D) - 0.5 * DT * cubic_J(path[n]))[1] for n in range(n0 + 1, M + 1))
    assert L == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert k.tail_logdet(path, params, target, n0, ws) == pytest.approx(expected, rel=1e-12, abs=1e-12)
    # The Jacobian of w -> tail rows, by central differences: its log det is -L.
    h = 1e-6
    jac = np.empty(((M - n0) * D, (M - n0) * D))
    for i in range(jac.shape[1]):
        cols = []
        for sign in (1.0, -1.0):
            wi = w.copy().ravel()
            wi[i] += sign * h
            t = path.copy()
            k.tail_solve(t, params, target, n0, wi.reshape(w.shape), ws)
            cols.append(t[n0 + 1 :].ravel())
        jac[:, i] = (cols[0] - cols[1]) / (2 * h)
    assert np.linalg.slogdet(jac)[1] == pytest.approx(-expected, abs=1e-6)


def test_tail_solve_reports_a_failed_step(cubic):
    """A residual so large that Newton cannot converge in its iterations is NaN, which the
    kernels reject (never a silently wrong row)."""
    k = cubic.model.kernels
    path = np.zeros((M + 1, D))
    w = np.full((M - LAST_OBS, D), np.nan)
    ws = k.tail_workspace(D, 2, 1)
    assert np.isnan(k.tail_solve(path, np.array([0.4]), cubic.target, LAST_OBS, w, ws))


def draws_of(problem, cfg, record, seed):
    return run_chains(problem, cfg, np.random.SeedSequence(seed).spawn(CHAINS), record)


@pytest.fixture(scope="module")
def cubic_runs(cubic):
    hmc = SamplerSettings(kernel="hmc", burnin="relax", relax_starts=2, hmc_warmup=1_000, hmc_leapfrog=4, thin=1)
    metropolis = SamplerSettings(anneal_sweeps=0, settle_sweeps=5_000, thin=10, adapt_every=50)
    return draws_of(cubic, hmc, 20_000, 1), draws_of(cubic, metropolis, 200_000, 2)


def wrong_moments(draws, problem):
    """Mean and RMS of the distribution a sampler would reach if it left the tail's
    log-Jacobian out: the true posterior times exp(+L), by reweighting the reference."""
    x = draws[..., : (M + 1) * D].reshape(-1, M + 1, D)
    L = np.zeros(x.shape[0])
    for n in range(LAST_OBS + 1, M + 1):
        for i in range(x.shape[0]):
            L[i] += np.linalg.slogdet(np.eye(D) - 0.5 * DT * cubic_J(x[i, n]))[1]
    wgt = np.exp(L - L.max())
    wgt /= wgt.sum()
    flat = draws.reshape(-1, draws.shape[-1])
    mean = wgt @ flat
    return mean, np.sqrt(wgt @ (flat - mean) ** 2)


def test_tail_hmc_matches_metropolis_on_a_nonlinear_posterior(cubic, cubic_runs):
    """Means and RMS of every path value and the parameter agree with the centred single-
    site Metropolis kernel within Z combined Monte Carlo standard errors; the same test
    would reject the posterior without the tail's Jacobian (power check)."""
    (mom_h, d_h), (mom_m, d_m) = cubic_runs
    se_mean = np.hypot(mcse(d_h), mcse(d_m))
    z_mean = (mom_h.mean - mom_m.mean) / se_mean
    assert np.abs(z_mean).max() < Z, f"means: worst |z| = {np.abs(z_mean).max():.2f} at {np.abs(z_mean).argmax()}"
    infl_h = ((d_h - mom_h.mean) ** 2 - mom_h.rms**2) / (2 * mom_h.rms)
    infl_m = ((d_m - mom_m.mean) ** 2 - mom_m.rms**2) / (2 * mom_m.rms)
    se_rms = np.hypot(mcse(infl_h), mcse(infl_m))
    z_rms = (mom_h.rms - mom_m.rms) / se_rms
    assert np.abs(z_rms).max() < Z, f"RMS: worst |z| = {np.abs(z_rms).max():.2f} at {np.abs(z_rms).argmax()}"
    # Power: the posterior without the log-Jacobian differs by more than the tolerance.
    mean_w, rms_w = wrong_moments(d_m, cubic)
    z_wrong = np.concatenate([(mom_h.mean - mean_w) / se_mean, (mom_h.rms - rms_w) / se_rms])
    assert np.abs(z_wrong).max() > 2 * Z, f"power: worst |z| = {np.abs(z_wrong).max():.2f}"


def test_tail_hmc_mixes(cubic_runs):
    """The tail kernel's chains agree (R-hat <= 1.01 everywhere) and the tail's values
    have bulk ESS >= 400 per chain (the issue's convergence criterion)."""
    (_, d_h), _ = cubic_runs
    ds = az.convert_to_dataset(d_h)
    assert float(az.rhat(ds)["x"].max()) <= 1.01
    ess_tail = az.ess(ds)["x"].values[(LAST_OBS + 1) * D : (M + 1) * D]
    assert ess_tail.min() >= 400 * CHAINS, ess_tail.round()


def test_tail_chunks_are_bit_identical(cubic):
    """A run split into calls (as the workflow's chunks and resumes do) gives the same
    chain, moments and samples bit for bit."""
    cfg = SamplerSettings(kernel="hmc", burnin="relax", relax_starts=1, hmc_warmup=200, hmc_leapfrog=4, thin=1)
    whole = init_state(cubic, cfg, 7)
    t_whole = sample(cubic, cfg, whole, cfg.burnin_sweeps + 600)
    split = init_state(cubic, cfg, 7)
    parts = [sample(cubic, cfg, split, n) for n in (cfg.burnin_sweeps + 150, 1, 449)]
    np.testing.assert_array_equal(whole.path, split.path)
    np.testing.assert_array_equal(whole.params, split.params)
    np.testing.assert_array_equal(whole.moments.mean, split.moments.mean)
    np.testing.assert_array_equal(whole.moments.m2, split.moments.m2)
    np.testing.assert_array_equal(t_whole.samples_path, np.concatenate([p.samples_path for p in parts]))
    np.testing.assert_array_equal(whole.kernels["hmc"].energy, split.kernels["hmc"].energy)
    for name in ("sample_energy", "sample_diverging"):
        np.testing.assert_array_equal(getattr(t_whole, name), np.concatenate([getattr(p, name) for p in parts]))
    assert np.isfinite(t_whole.sample_energy).all() and t_whole.sample_energy[-1] == whole.kernels["hmc"].energy[1]


@pytest.mark.parametrize("rule", ["dual-averaging", "windows"])
def test_the_step_adapts_on_the_integrator_not_on_the_jacobian(cubic, rule):
    """With an integration time, the change of L over a trajectory does not shrink with
    the step, so the acceptance of the whole energy change saturates below the target on
    this posterior; adapted on it, the step fell to about 0.0003 (0.0015 of hmc_step,
    the leapfrog count at its cap: the prediction experiment's collapsed chain). The
    step adapts on the integrator's own energy error, and stays above the summary's
    collapse threshold; the whole test still decides the chain (it accepts less)."""
    from depi.diagnostics import STEP_COLLAPSE

    s = SamplerSettings(kernel="hmc", burnin="relax", relax_starts=1, hmc_warmup=1_000, hmc_trajectory=1.0,
                        hmc_adaptation=rule, thin=1)  # fmt: skip
    state = init_state(cubic, s, 1)
    sample(cubic, s, state, s.burnin_sweeps)
    trace = sample(cubic, s, state, 1_000)
    assert state.kernels["hmc"].step[0] > STEP_COLLAPSE * s.hmc_step
    assert np.nanmean(trace.accept[:, 2]) < s.hmc_target_accept - 0.15  # L's change rejects on its own


def test_head_target_keeps_the_types(cubic):
    """The head's target is views of the same dtypes and layouts (no recompilation)."""
    t = cubic.target
    h = head_target(t, LAST_OBS + 1)
    assert h.y.shape == (LAST_OBS + 1, D) and h.u.shape[0] == LAST_OBS + 1
    for a, b in ((t.y, h.y), (t.mask, h.mask), (t.u, h.u)):
        assert a.dtype == b.dtype and b.flags.c_contiguous


def test_seeding_relaxes_the_head_and_forecasts_the_tail(cubic):
    """With an unobserved tail the seeding relaxes rows 0..n0 alone (the same draws as
    seeding the head problem) and extends the result by the model's forecast: every tail
    residual 0, so A0 of the whole path is the head's minimum."""
    from depi.burnin import seed_by_relaxation

    s = SamplerSettings(kernel="hmc", burnin="relax", relax_starts=2, relax_ladder=3, relax_transitions=5)
    path, params, actions = seed_by_relaxation(cubic, s, np.random.default_rng(4))
    head = cubic.head(LAST_OBS + 1)
    h_path, h_params, h_actions = seed_by_relaxation(head, s, np.random.default_rng(4))
    np.testing.assert_array_equal(path[: LAST_OBS + 1], h_path)
    np.testing.assert_array_equal(params, h_params)
    np.testing.assert_array_equal(actions, h_actions)
    g = path[1:] - path[:-1] - 0.5 * DT * (cubic_F(path[1:], params) + cubic_F(path[:-1], params))
    assert np.abs(g[LAST_OBS:]).max() < 1e-12
    assert cubic.action(path, params) == pytest.approx(head.action(h_path, h_params), rel=1e-12)
    assert head.m == LAST_OBS and cubic.head(M + 1) is cubic
    # The recording's record of the seeding: every step's head extended the same way.
    from depi.burnin import Seeding

    kept = Seeding.allocate(cubic, s)
    seed_by_relaxation(cubic, s, np.random.default_rng(4), kept)
    assert kept.path.shape[2] == M + 1 and kept.winner == int(np.argmin(actions))
    np.testing.assert_array_equal(kept.path[kept.winner, -1], path)
    np.testing.assert_allclose(kept.action[:, -1], actions, rtol=1e-12)
    with pytest.raises(ValueError, match="rows"):
        cubic.head(M + 2)
