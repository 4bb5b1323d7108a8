"""Single-site Metropolis and preconditioned HMC sample the same non-Gaussian posterior.

The posterior: a short Lorenz96 twin window (D = 6, m = 12, dt = 0.05, components 0 and 3
observed at every n, Rm = 8, Rf = 20, f estimated). The model is quadratic in the path,
so exp(-A0) is not Gaussian: skewness down to -0.5 (20-30 MCSE from zero) and excess
kurtosis up to about 1, at the start of the window (x_5 and x_2 at n = 0..2). Both
kernels start from the engine's seeding (``burnin: relax``, the lowest of 8 annealed
relaxations), which is the minimum the truth relaxes to (A0 = 8.08, f = 8.1; the other
minima found lie at A0 >= 25.7, so their basins carry a negligible share of the mass).
Plain L-BFGS-B from random paths is not a good start here: 20 of 20 end at A0 = 25.7
(f = 4.4). In an earlier version of this test (Rf = 10, started from such a minimum)
a chain of either kernel left that basin for the lower one at a random, late time, and 2
of 20 seeds "disagreed" with |z| = 12 and 79.
Each chain then has its own burn-in at beta = 1 (Metropolis: ``settle_sweeps`` with
step adaptation; HMC: ``hmc_warmup`` transitions); two chains per kernel. About 30 s of
CPU (60 s with a cold Numba cache), one core.

Comparison, for each of the S = (m + 1) D + 1 = 79 values (every x_a(n) and f) and each
statistic T, estimated from a kernel's pooled thinned draws:

    z = (T_hmc - T_met) / sqrt(MCSE_hmc^2 + MCSE_met^2)

(the kernels' chains are independent, so the variances add). MCSE: to first order a
statistic is the mean of its influence function psi over the draws (delta method), so
its MCSE is arviz's ``az.mcse(method="mean")`` of psi over the (chain, draw) array: the
sd of psi over sqrt(ESS of psi), ESS from the autocorrelation of the split chains. With
d = x - mean, m_k the k-th central moment, sd = sqrt(m2), g1 = m3 / sd^3,
g2 = m4 / m2^2 - 3 (the general forms, not their Gaussian special cases):

    mean      psi = d
    RMS       psi = (d^2 - m2) / (2 sd)
    skewness  psi = (d^3 - 3 m2 d) / sd^3 - 1.5 g1 (d^2 - m2) / m2
    kurtosis  psi = (d^4 - 4 m3 d) / m2^2 - 2 (g2 + 3) (d^2 - m2) / m2

(additive constants do not change an MCSE).

Tolerance, means and RMS: under agreement each z is approximately N(0, 1). All
N = 2 S = 158 of them are tested against one bound, the Sidak bound for a family-wise
false-alarm rate ALPHA = 1e-3: P(max |z| > z*) = 1 - (1 - p)^N for independent z's with
p = 2 (1 - Phi(z*)), so z* = Phi^-1(1 - p / 2) with p = 1 - (1 - ALPHA)^(1/N): z* = 4.51.
The z's of neighbouring path values are positively correlated, which can only lower the
rate (Sidak's inequality). Measured over 20 chain seeds: max |z| 2.0-3.8 (median 2.6),
no false alarm; E z^2 = 1.2 (0.7-1.0 in runs 3-12 times longer), i.e. the MCSEs are
about right but not exact, which could raise the rate to a few 1e-3 at most.

Skewness and kurtosis are compared only coarsely, against COARSE z* = 1.5 z* = 6.77:
their MCSEs are not honest at this run length. Their influence functions involve the 6th
and 8th moments, and where the posterior is heavy-tailed (x_5 at n = 0..2) the spread of
the estimates over 20 seeds was 1.3-1.5 times their MCSE for both kernels (median over
all values 1.0), and the estimates there are skewed, dominated by rare excursions (the
Metropolis kurtosis of x_5(0) averaged 0.71 against HMC's 0.87 at this length; 0.79
against 0.87, z = 0.6, with 4 x 10 M sweeps and 4 x 500 k transitions). |z| > 4
occurred 3 times in 3,160 comparisons (0.2 expected for N(0, 1)), max |z| 4.5. The
factor 1.5 is that measured worst ratio, so the bound is about z* in units of the true
spread; the false-alarm rate of this part is therefore only roughly ALPHA. It catches
gross errors such as a reversed skewness (below); a kernel that sampled a Gaussian
approximation (|z| about half as large, 5-13 over the 20 seeds) only most of the time.

Power: the same comparisons, with the HMC draws altered, must fail.
- Spread 6 % wider (draws scaled by 1 + INFLATE about their mean): the RMS z's are then
  about 0.06 RMS / sqrt(MCSE_hmc^2 + MCSE_met^2) (about 0.06 sqrt(2 ESS) when Metropolis
  dominates the error), expected 8-10 for the median value at these run lengths: over 20
  seeds the smallest max |z| was 10.7 and at least 87 % of the values exceeded z* on
  their own. Asserted: max |z| > z* + 2 and more than half the values detected.
- Skewness reversed (draws mirrored about their mean): z about -2 g1 / MCSE at the
  skewed values; over 20 seeds max |z| 10.6-26 (median 16), asserted above 1.5 z*.
"""

from __future__ import annotations

import numpy as np
import pytest
from chains import mcse
from conftest import twin_settings
from scipy.stats import norm

from depi.burnin import seed_by_relaxation
from depi.models import get_model
from depi.moments import Moments
from depi.problem import Problem
from depi.relax import relax
from depi.sampler import SamplerSettings, init_state, sample
from depi.twin import make_twin

D, M, OBSERVED, DT, RM, RF = 6, 12, (0, 3), 0.05, 8.0, 20.0
TWIN_SEED, RELAX_STARTS = 1, 8
MIN_GAP = 10.0  # the other minima found lie at least this much higher in A0
CHAIN_SEED = 2024
CHAINS = 2  # per kernel
METROPOLIS = dict(kernel="metropolis", burnin="paper", anneal_sweeps=0, settle_sweeps=20_000, thin=50,
                  trace_stride=1_000, end_stride=10_000)  # fmt: skip
MET_RECORD = 800_000  # sweeps per chain
HMC = dict(kernel="hmc", burnin="paper", anneal_sweeps=0, settle_sweeps=0, hmc_warmup=1_000, thin=1,
           trace_stride=1_000, end_stride=10_000)  # fmt: skip
HMC_RECORD = 60_000  # transitions per chain
# The Gaussian-split integrator (hmc_integrator: split), with the integration time and step
# adaptation it needs (config.yaml's), compared with Metropolis in the same way.
HMC_SPLIT = dict(HMC, hmc_trajectory=2.4, hmc_adaptation="dual-averaging", hmc_integrator="split")
# Two Laplace moves of f before every transition (hmc_param_moves, depi.kernels.laplace): the
# path carried along f's step through its conditional mode and Hessian, which here depend on
# f (the model is quadratic in the path), so the move's Jacobian det L(f) / det L(f') is not 1.
HMC_MOVES = dict(HMC, hmc_trajectory=2.4, hmc_adaptation="dual-averaging", hmc_param_moves=2)
ALPHA = 1e-3  # family-wise false-alarm rate of the mean and RMS comparison
INFLATE = 0.06  # power check: HMC spread 6 % wider
COARSE = 1.5  # skewness and kurtosis: bound COARSE z* (their MCSEs are up to 1.5 x too small)
STATS = ("mean", "rms", "skewness", "kurtosis")


def sidak_bound(n_tests: int, alpha: float = ALPHA) -> float:
    """z* with P(max of n independent |N(0, 1)| > z*) = alpha."""
    p = -np.expm1(np.log1p(-alpha) / n_tests)
    return float(norm.isf(p / 2))


def problem():
    """The twin data and the estimation problem."""
    model = get_model("lorenz96")
    twin = make_twin(model, D, [8.17], **twin_settings(dt=DT, m=M, m_pred=0, observed=OBSERVED, obs_stride=1,
                                                      seed=TWIN_SEED))
    return twin, Problem(model, twin.obs, Rm=RM, Rf=RF, measurement="gaussian")


def run_kernel(pb, start, settings: dict, record: int, seeds) -> np.ndarray:
    """(chain, draw, S) recorded thinned draws of every path value and f, one chain per seed."""
    cfg = SamplerSettings(**settings)
    draws = []
    for seed in seeds:
        state = init_state(pb, cfg, seed)
        state.path, state.params = start[0].copy(), start[1].copy()
        trace = sample(pb, cfg, state, cfg.burnin_sweeps + record)
        n = len(trace.sample_sweep)
        draws.append(np.concatenate([trace.samples_path.reshape(n, -1), trace.samples_params], axis=1))
    return np.stack(draws)


def run(seed: int = CHAIN_SEED) -> dict:
    """Both kernels' draws from the seeded start, and what the start is."""
    twin, pb = problem()
    cfg = SamplerSettings(kernel="hmc", burnin="relax", relax_starts=RELAX_STARTS)
    path, params, actions = seed_by_relaxation(pb, cfg, np.random.default_rng(TWIN_SEED))
    met_seeds, hmc_seeds, split_seeds, moves_seeds = np.random.SeedSequence(seed).spawn(4)
    return dict(
        problem=pb, actions=actions, start_action=pb.action(path, params),
        truth_minimum=relax(pb, twin.truth, twin.params, method="lbfgs", gtol=1e-5).action,
        met=run_kernel(pb, (path, params), METROPOLIS, MET_RECORD, met_seeds.spawn(CHAINS)),
        hmc=run_kernel(pb, (path, params), HMC, HMC_RECORD, hmc_seeds.spawn(CHAINS)),
        split=run_kernel(pb, (path, params), HMC_SPLIT, HMC_RECORD, split_seeds.spawn(CHAINS)),
        moves=run_kernel(pb, (path, params), HMC_MOVES, HMC_RECORD, moves_seeds.spawn(CHAINS)),
    )  # fmt: skip


def estimates(draws: np.ndarray, stats=STATS) -> tuple[dict, dict]:
    """Each statistic of every value over the pooled draws, and its MCSE (delta method)."""
    mom = Moments.of_samples(draws.reshape(-1, draws.shape[-1]))
    n = mom.count
    mean, m2, m3 = mom.mean, mom.m2 / n, mom.m3 / n
    sd, g1, g2 = np.sqrt(m2), mom.skewness, mom.kurtosis
    value = {"mean": mean, "rms": sd, "skewness": g1, "kurtosis": g2}
    d = draws - mean
    v = d * d - m2
    psi = {
        "mean": lambda: d,
        "rms": lambda: v / (2 * sd),
        "skewness": lambda: (d * d * d - 3 * m2 * d) / sd**3 - 1.5 * g1 * v / m2,
        "kurtosis": lambda: (d**4 - 4 * m3 * d) / m2**2 - 2 * (g2 + 3) * v / m2,
    }
    return {k: value[k] for k in stats}, {k: mcse(psi[k]()) for k in stats}


def z_scores(a: tuple[dict, dict], b: tuple[dict, dict]) -> dict:
    """z of b - a for each statistic in b, from two kernels' (value, MCSE) :func:`estimates`."""
    (va, sa), (vb, sb) = a, b
    return {k: (vb[k] - va[k]) / np.hypot(sb[k], sa[k]) for k in vb}


def scaled(draws: np.ndarray, factor: float) -> np.ndarray:
    """The draws scaled by ``factor`` about their pooled mean (-1: mirrored)."""
    mean = draws.reshape(-1, draws.shape[-1]).mean(0)
    return mean + factor * (draws - mean)


def max_abs(z: dict, stats) -> float:
    return float(max(np.abs(z[k]).max() for k in stats))


def worst(z: dict, stats) -> str:
    return ", ".join(f"{k} {np.abs(z[k]).max():.2f} (value {np.abs(z[k]).argmax()})" for k in stats)


@pytest.fixture(scope="module")
def result():
    r = run()
    met, hmc, split, moves = r.pop("met"), r.pop("hmc"), r.pop("split"), r.pop("moves")
    r["shapes"] = met.shape, hmc.shape
    est_met, r["est_hmc"] = estimates(met), estimates(hmc)
    r["z"] = z_scores(est_met, r["est_hmc"])
    r["z_split"] = z_scores(est_met, estimates(split))
    r["z_split_wide"] = z_scores(est_met, estimates(scaled(split, 1 + INFLATE), ["rms"]))
    r["z_moves"] = z_scores(est_met, estimates(moves))
    r["z_moves_wide"] = z_scores(est_met, estimates(scaled(moves, 1 + INFLATE), ["rms"]))
    r["z_wide"] = z_scores(est_met, estimates(scaled(hmc, 1 + INFLATE), ["rms"]))
    r["z_mirrored"] = z_scores(est_met, estimates(scaled(hmc, -1.0), ["skewness"]))
    r["bound"] = sidak_bound(2 * r["z"]["mean"].size)
    return r


def test_start_is_the_lowest_minimum_and_the_posterior_not_gaussian(result):
    pb, actions = result["problem"], np.sort(result["actions"])
    S = (pb.m + 1) * pb.D + pb.K
    assert result["shapes"] == ((CHAINS, MET_RECORD // METROPOLIS["thin"], S), (CHAINS, HMC_RECORD, S))
    # Both kernels start at the minimum the truth relaxes to, the lowest of the seeding
    # relaxations and reached by several; the others found lie far higher in A0.
    assert abs(result["start_action"] - result["truth_minimum"]) < 1e-2, (result["start_action"], actions)
    lowest = actions < actions[0] + 1e-2
    assert lowest.sum() >= 3 and np.all(actions[~lowest] > actions[0] + MIN_GAP), actions
    # A real non-Gaussian posterior: skewness far beyond its MCSE, and some excess kurtosis.
    value, err = result["est_hmc"]
    assert np.abs(value["skewness"] / err["skewness"]).max() > 10
    assert value["kurtosis"].max() > 0.3


def test_means_and_rms_agree_within_monte_carlo_error(result):
    z, bound = result["z"], result["bound"]
    stats = ("mean", "rms")
    assert max_abs(z, stats) < bound, f"max |z| = {max_abs(z, stats):.2f} >= {bound:.2f}: {worst(z, stats)}"


def test_the_split_integrator_agrees_too(result):
    """HMC with the Gaussian-split integrator against Metropolis: means and RMS within the
    same bound, skewness and kurtosis coarsely, and a 6 % wider spread of its draws seen."""
    assert_agrees(result, "split")


def test_the_laplace_moves_agree_too(result):
    """HMC with two Laplace moves of f before every transition against Metropolis: the
    same bounds, and a 6 % wider spread of its draws seen."""
    assert_agrees(result, "moves")


def assert_agrees(result, name: str) -> None:
    """Another HMC variant's z's (``z_<name>``) against Metropolis: means and RMS within
    the bound, skewness and kurtosis coarsely, and its draws spread 6 % wider detected."""
    z, bound = result[f"z_{name}"], result["bound"]
    stats = ("mean", "rms")
    assert max_abs(z, stats) < bound, f"max |z| = {max_abs(z, stats):.2f} >= {bound:.2f}: {worst(z, stats)}"
    stats = ("skewness", "kurtosis")
    assert max_abs(z, stats) < COARSE * bound, f"max |z| = {max_abs(z, stats):.2f}: {worst(z, stats)}"
    wide = result[f"z_{name}_wide"]["rms"]
    assert np.abs(wide).max() > bound + 2 and np.mean(np.abs(wide) > bound) > 0.5, np.sort(np.abs(wide))


def test_a_six_percent_wider_spread_would_be_detected(result):
    z, bound = result["z_wide"]["rms"], result["bound"]
    assert np.abs(z).max() > bound + 2, f"max |z| = {np.abs(z).max():.2f} (bound {bound:.2f})"
    # Not one lucky value: most values are detected on their own.
    assert np.mean(np.abs(z) > bound) > 0.5, np.sort(np.abs(z))


def test_skewness_and_kurtosis_agree_coarsely(result):
    z, bound = result["z"], COARSE * result["bound"]
    stats = ("skewness", "kurtosis")
    assert max_abs(z, stats) < bound, f"max |z| = {max_abs(z, stats):.2f} >= {bound:.2f}: {worst(z, stats)}"


def test_a_reversed_skewness_would_be_detected(result):
    z, bound = result["z_mirrored"]["skewness"], COARSE * result["bound"]
    assert np.abs(z).max() > bound, f"max |z| = {np.abs(z).max():.2f} (bound {bound:.2f})"
