"""On the linear model the path posterior is exactly Gaussian: the sampled moments must
agree with the solved mean and covariance within Monte Carlo error."""

import naive
import numpy as np
import pytest
from chains import mcse, mean_z, rms_z, run_chains

from depi.kernels import banded, blocks
from depi.models import get_model
from depi.problem import Observations, Problem
from depi.sampler import SamplerSettings

Z = 4.0  # allowed deviation in Monte Carlo standard errors
CHAINS = 4


# (settings, recorded sweeps or transitions): the single-site Metropolis kernel, and the
# preconditioned HMC and MALA kernels seeded by relaxations.
KERNELS = {
    "metropolis": (dict(anneal_sweeps=0, settle_sweeps=5_000, thin=10, adapt_every=50), 200_000),
    "hmc": (dict(kernel="hmc", burnin="relax", relax_starts=2, hmc_warmup=1_000, hmc_leapfrog=4, thin=1), 20_000),
    "mala": (dict(kernel="mala", burnin="relax", relax_starts=2, hmc_warmup=1_000, thin=1), 20_000),
    # config.yaml's HMC: an integration time, the leapfrog steps following the adapted step;
    # with nakl.yaml's mass matrix remade from warm-up states
    "hmc_T": (dict(kernel="hmc", burnin="relax", relax_starts=2, hmc_warmup=1_000, hmc_trajectory=2.4,
                   hmc_metric_states=20, thin=1), 20_000),
    # the step adapted by dual averaging (the others: every hmc_adapt_every transitions, the default)
    "hmc_DA": (dict(kernel="hmc", burnin="relax", relax_starts=2, hmc_warmup=1_000, hmc_trajectory=2.4,
                    hmc_metric_states=20, hmc_adaptation="dual-averaging", thin=1), 20_000),
}
# The Gaussian-split integrator (hmc_integrator: split): centred at the seeded minimum, the
# posterior's mode, it is exact here and the step stops at the integration time; with the
# mass matrix remade from warm-up states its centre is their mean, off the mode, so the
# steps through the rest of A0 (a linear term here) carry the trajectory's error. (With a
# tail the kernel keeps the leapfrog: that case checks the setting changes nothing there.)
KERNELS["hmc_split"] = (dict(kernel="hmc", burnin="relax", relax_starts=2, hmc_warmup=1_000, hmc_trajectory=2.4,
                             hmc_adaptation="dual-averaging", hmc_integrator="split", thin=1), 20_000)
KERNELS["hmc_split_metric"] = (dict(kernel="hmc", burnin="relax", relax_starts=2, hmc_warmup=1_000, hmc_trajectory=2.4,
                                    hmc_metric_states=20, hmc_adaptation="dual-averaging", hmc_integrator="split",
                                    thin=1), 20_000)
# The same with the mass matrix's band factor in float32, as a large problem keeps it
# (depi.kernels.banded.kept_band; here forced by FLOAT32_ENTRIES = 0).
KERNELS["hmc_DA_f32"] = KERNELS["hmc_DA"]
# The same with the mass matrix's factor leaving out part of its band (hmc_factor_drop,
# depi.gauss_newton.factor; config.yaml's 0.01 leaves the whole band at D = 12, 0.1 here
# keeps offsets 0 and 12..17 of 17): another mass matrix, and the chain still exact.
KERNELS["hmc_DA_gap"] = (dict(KERNELS["hmc_DA"][0], hmc_factor_drop=0.1), 20_000)
# HMC in time blocks (depi.kernels.blocks): the 11 rows in blocks of 4 at 2 offsets (3 or 4 blocks, both
# colours), the parameter drawn given the path; with its Hessian remade from warm-up states too.
KERNELS["blocks"] = (dict(kernel="blocks", burnin="relax", relax_starts=2, hmc_warmup=1_000, hmc_trajectory=2.4,
                          hmc_adaptation="dual-averaging", blocks_rows=4, blocks_offsets=2, thin=1), 20_000)
KERNELS["blocks_metric"] = (dict(KERNELS["blocks"][0], hmc_metric_states=20), 20_000)
# The blocks' factors in float32, as a large problem keeps them (kept_band, forced).
KERNELS["blocks_f32"] = KERNELS["blocks"]
# Two Laplace moves of p before every HMC transition (hmc_param_moves, depi.kernels.laplace):
# here the path's conditional mode is affine in p and its Hessian constant, so each move is
# a random-walk Metropolis step on p's marginal with the path carried along exactly.
KERNELS["hmc_moves"] = (dict(kernel="hmc", burnin="relax", relax_starts=2, hmc_warmup=1_000, hmc_trajectory=2.4,
                             hmc_adaptation="dual-averaging", hmc_param_moves=2, thin=1), 20_000)


# The action's weights: one number, or one per component (the paper's R_m(l), R_f(a)),
# deliberately unequal.
WEIGHTS = {"equal": (4.0, 4.0), "per-component": ((4.0, 1.0, 9.0, 2.5), (4.0, 16.0, 1.0, 8.0))}


# Where the data are: every component at even n (the odd-n values unobserved), or the
# same up to n = 6 only, so that the window runs 4 rows past the data: the HMC kernel then
# samples that tail in its model-error coordinates (depi.kernels.tail). (Leaving a
# component unobserved throughout makes this posterior so ill-conditioned, condition
# number > 1e3, that single-site moves need far longer runs than a test can afford.)
# "wide": the "even" pattern with D = 12 components, where the mass matrix's band orders
# them otherwise than 0 .. D-1 (depi.kernels.banded.band_order: w = 17, not 23).
# "short_tail": data up to n = 8, the window 2 rows past it, no more than the data's own
# gap: what kernel blocks accepts (it refuses a longer tail, depi.kernels.blocks.init).
PATTERNS = {"even": (4, 10), "tail": (4, 6), "wide": (12, 10), "short_tail": (4, 8)}
CASES = [(k, w, "even") for k in ("metropolis", "hmc", "mala") for w in WEIGHTS] + [("hmc", w, "tail") for w in WEIGHTS]
CASES += [("hmc_T", "per-component", "even"), ("hmc_T", "equal", "tail"), ("hmc_T", "equal", "wide"),
          ("hmc_DA", "equal", "even"), ("hmc_DA", "equal", "tail"), ("hmc_DA_f32", "equal", "wide"), ("hmc_DA_gap", "equal", "wide"),
          ("hmc_split", "per-component", "even"), ("hmc_split", "equal", "tail"),
          ("hmc_split_metric", "per-component", "even"), ("hmc_split_metric", "equal", "wide"),
          ("blocks", "per-component", "even"), ("blocks", "equal", "short_tail"), ("blocks_metric", "equal", "wide"),
          ("blocks_f32", "per-component", "even"), ("hmc_moves", "per-component", "even"), ("hmc_moves", "equal", "wide")]


@pytest.fixture(scope="module", params=CASES, ids="-".join)
def run(request):
    with pytest.MonkeyPatch.context() as patch:
        if request.param[0].endswith("_f32"):
            patch.setattr(banded, "FLOAT32_ENTRIES", 0)
        return sampled(request.param)


def sampled(param):
    m = 10
    rng = np.random.default_rng(11)
    kernel, weights, pattern = param
    D, last = PATTERNS[pattern]
    mask = np.zeros((m + 1, D), bool)
    mask[: last + 1 : 2, :] = True
    y = rng.normal(1.0, 1.0, size=(m + 1, D))
    Rm, Rf = WEIGHTS[weights]
    problem = Problem(get_model("linear"), Observations(np.where(mask, y, np.nan), mask, 0.3), Rm=Rm, Rf=Rf,
                      measurement="gaussian")
    if pattern == "wide":
        assert problem.band[1] == 17 and not np.array_equal(problem.target.order, np.arange(D))
    settings, record = KERNELS[kernel]
    cfg = SamplerSettings(**settings)
    seeds = np.random.SeedSequence(5).spawn(CHAINS)
    states = []
    moments, draws = run_chains(problem, cfg, seeds, record, states)
    if kernel.endswith("_f32") and kernel.startswith("hmc"):
        assert all(s.kernels["hmc"].band.dtype == np.float32 for s in states)
    if kernel.endswith("_f32") and kernel.startswith("blocks"):  # the last chain's factors, kept for its Hessian
        assert blocks._FACTORS and all(f.cols.dtype == f.rowb.dtype == np.float32 for f in blocks._FACTORS.values())
    if kernel.endswith("_gap"):
        layouts = [banded.columns(s.kernels["hmc"].band) for s in states]
        assert all(c.far - c.near - 1 >= 6 for c in layouts), [(c.near, c.far) for c in layouts]
    mean, cov = naive.gaussian_posterior(problem)
    return problem, moments, draws, mean, np.sqrt(np.diag(cov)), record


def test_posterior_is_proper_and_recorded_everything(run):
    problem, moments, draws, mean, sd, record = run
    assert moments.count == CHAINS * record
    assert np.isfinite(sd).all() and (sd > 0).all()
    assert draws.shape == (CHAINS, 20_000, (problem.m + 1) * problem.D + problem.K)  # 45 or, D = 12, 133


def test_means_match_exact_posterior(run):
    _, moments, draws, mean, sd, _ = run
    z = mean_z(moments, draws, mean)
    assert np.abs(z).max() < Z, f"worst |z| = {np.abs(z).max():.2f} at site {np.abs(z).argmax()}"


def test_rms_matches_exact_posterior(run):
    _, moments, draws, mean, sd, _ = run
    z = rms_z(moments, draws, mean, sd)
    assert np.abs(z).max() < Z, f"worst |z| = {np.abs(z).max():.2f} at site {np.abs(z).argmax()}"


def test_skewness_and_kurtosis_consistent_with_zero(run):
    _, moments, draws, mean, sd, _ = run
    u = (draws - mean) / sd
    # Influence functions of sample skewness and excess kurtosis at a Gaussian.
    z_skew = moments.skewness / mcse(u**3 - 3 * u)
    z_kurt = moments.kurtosis / mcse(u**4 - 6 * u**2 + 3)
    assert np.abs(z_skew).max() < Z, f"worst skewness |z| = {np.abs(z_skew).max():.2f}"
    assert np.abs(z_kurt).max() < Z, f"worst kurtosis |z| = {np.abs(z_kurt).max():.2f}"


def test_wrong_posterior_would_be_detected(run):
    """The tolerance is tight enough to see a 5% error in the posterior spread."""
    _, moments, draws, mean, sd, _ = run
    infl = ((draws - mean) ** 2 - sd**2) / (2 * sd)
    z = (moments.rms - 1.05 * sd) / mcse(infl)
    assert np.abs(z).max() > Z
