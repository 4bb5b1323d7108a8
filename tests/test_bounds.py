"""HMC at a parameter's bound: trajectories are reflected there (depi.kernels.hmc
reflect_drift), so the chain samples the posterior truncated by the bounds exactly, and
the warm-up's step does not collapse where the posterior leans on a bound.

The posterior is the linear model's (exactly Gaussian, tests/naive.py) cut by bounds on
its parameter p at 0.25 sd below p's mean: p's marginal is then a truncated normal
(scipy.stats.truncnorm), and each path value given p is Gaussian with the untruncated
conditional, so every mean and RMS is known exactly."""

import naive
import numpy as np
import pytest
from chains import linear_problem, mean_z, rms_z, run_chains
from scipy.stats import truncnorm

from depi.sampler import SamplerSettings, init_state, sample

Z = 4.0  # allowed deviation in Monte Carlo standard errors (45 values), as test_gaussian_posterior
CHAINS = 4
RECORD = 20_000
#: config.yaml's HMC (integration time, dual averaging) on the seeding by relaxations.
HMC = dict(kernel="hmc", burnin="relax", relax_starts=2, hmc_warmup=1_000, hmc_trajectory=2.4,
           hmc_adaptation="dual-averaging", thin=1)  # fmt: skip


def truncated_moments(mean, cov, lo, hi):
    """Exact means and sds of the Gaussian N(mean, cov) over z = (path, p) with p (the
    last coordinate) cut to [lo, hi]."""
    mu_p, var_p = mean[-1], cov[-1, -1]
    s = np.sqrt(var_p)
    tn = truncnorm((lo - mu_p) / s, (hi - mu_p) / s, loc=mu_p, scale=s)
    b = cov[:, -1] / var_p  # regression of each value on p
    m = mean + b * (tn.mean() - mu_p)
    var = np.diag(cov) - b**2 * var_p + b**2 * tn.var()
    return m, np.sqrt(var)


@pytest.fixture(scope="module")
def free():
    problem = linear_problem()
    mean, cov = naive.gaussian_posterior(problem)
    return problem, mean, cov


@pytest.fixture(scope="module")
def cut(free):
    _, mean, cov = free
    sd_p = np.sqrt(cov[-1, -1])
    lo, hi = mean[-1] - 0.25 * sd_p, mean[-1] + 4.0 * sd_p
    problem = linear_problem(bounds=((lo, hi),))
    cfg = SamplerSettings(**HMC)
    moments, draws = run_chains(problem, cfg, np.random.SeedSequence(5).spawn(CHAINS), RECORD)
    exact_mean, exact_sd = truncated_moments(mean, cov, lo, hi)
    return problem, moments, draws, exact_mean, exact_sd, (lo, hi)


def test_the_draws_stay_within_the_bounds_and_lean_on_the_lower_one(cut):
    _, _, draws, _, _, (lo, hi) = cut
    p = draws[..., -1]
    assert lo <= p.min() and p.max() <= hi
    # A truncated normal cut 0.25 sd below its mode: about 10 % of its mass lies within 0.05 sd of lo.
    assert np.mean(p < lo + 0.05 * (hi - lo) / 4.25) > 0.03


def test_means_match_the_exact_truncated_posterior(cut):
    _, moments, draws, exact_mean, _, _ = cut
    z = mean_z(moments, draws, exact_mean)
    assert np.abs(z).max() < Z, f"worst |z| = {np.abs(z).max():.2f} at value {np.abs(z).argmax()}"


def test_rms_matches_the_exact_truncated_posterior(cut):
    _, moments, draws, exact_mean, exact_sd, _ = cut
    z = rms_z(moments, draws, exact_mean, exact_sd)
    assert np.abs(z).max() < Z, f"worst |z| = {np.abs(z).max():.2f} at value {np.abs(z).argmax()}"


def test_the_untruncated_posterior_would_be_detected(cut, free):
    """Power: the same comparison against the posterior without the bounds fails."""
    _, moments, draws, _, _, _ = cut
    _, mean, _ = free
    z = mean_z(moments, draws, mean)
    assert np.abs(z[-1]) > Z


def test_the_step_does_not_collapse_at_the_bound(free):
    """The warm-up's adapted step with p leaning on its bound stays within a factor 2 of
    the step without the bound (trajectories that touched the bound used to be rejected,
    which drove dual averaging's step towards 0)."""
    problem, mean, cov = free
    sd_p = np.sqrt(cov[-1, -1])
    cfg = SamplerSettings(**HMC)
    steps = []
    for bounds in (None, ((mean[-1] - 0.25 * sd_p, mean[-1] + 4.0 * sd_p),)):
        pr = problem if bounds is None else linear_problem(bounds=bounds)
        state = init_state(pr, cfg, 7)
        trace = sample(pr, cfg, state, cfg.burnin_sweeps + 200)
        steps.append(float(state.kernels["hmc"].step[0]))
        rec = trace.trace_sweep >= cfg.burnin_sweeps
        assert np.nanmean(trace.accept[rec, 0]) > 0.6
    assert steps[1] > 0.5 * steps[0], f"adapted step {steps[1]:.4g} with the bound against {steps[0]:.4g} without"
