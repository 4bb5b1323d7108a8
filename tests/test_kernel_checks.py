"""The summary's checks of the recording kernel (:func:`depi.diagnostics.kernel_warnings`:
the adapted step, the recorded acceptance, E-BFMI, divergent transitions):
each is provoked by a real chain on an exactly Gaussian posterior with a kernel made
bad in one way, and stays silent on the healthy kernel."""

from collections import namedtuple

import arviz as az
import numpy as np
import pytest
from chains import linear_problem

from depi.diagnostics import EBFMI_MIN, ebfmi, kernel_warnings
from depi.gauss_newton import gauss_newton_factor
from depi.kernels import KERNELS
from depi.problem import Problem
from depi.reduce import recorded_acceptance
from depi.sampler import SamplerSettings, init_state, sample

RECORD = 3000


@pytest.fixture(scope="module")
def problem():
    return linear_problem()


def checks(problem, settings, metric_scale=1.0, shift=0.0, chains=2):
    """Run ``chains`` chains (metric_scale != 1: with the mass matrix's Hessian multiplied
    by it, a metric that does not fit the posterior; shift: the seeded path moved by
    that much, far out in the tail); return the kernel's warnings and the per-chain
    figures they come from."""
    kernel = KERNELS[settings.kernel]
    tunings, accepts, diverging = [], [], []
    for seed in np.random.SeedSequence(3).spawn(chains):
        state = init_state(problem, settings, seed)
        state.path = state.path + shift
        if metric_scale != 1.0:
            wrong = Problem(problem.model, problem.obs, Rm=problem.Rm * metric_scale, Rf=problem.Rf * metric_scale,
                            measurement="gaussian")  # fmt: skip
            band, border = gauss_newton_factor(wrong, state.path, state.params)
            state.kernels[settings.kernel] = state.kernels[settings.kernel]._replace(band=band, border=border)
        trace = sample(problem, settings, state, settings.burnin_sweeps + RECORD)
        tunings.append(kernel.tuning(settings, state.kernels[settings.kernel]))
        accepts.append(recorded_acceptance([trace], settings.burnin_sweeps, tunings[-1]["target_accept"]))
        diverging.append((int(trace.sample_diverging.sum()), trace.sample_diverging.size))
    t0 = tunings[0]
    steps = [t["step"] for t in tunings]
    energies = [t["energy"] for t in tunings]
    warnings = kernel_warnings(settings.kernel, t0["initial_step"], t0["target_accept"], steps, accepts, energies,
                               diverging)  # fmt: skip
    return warnings, {"step_ratio": np.array(steps) / t0["initial_step"], "accept": np.array(accepts),
                      "ebfmi": np.array([ebfmi(e) for e in energies]), "diverging": np.array(diverging)}  # fmt: skip


HEALTHY = dict(kernel="hmc", burnin="relax", relax_starts=1, hmc_warmup=500, hmc_leapfrog=4, thin=1)


def test_healthy_kernel_raises_no_warning(problem):
    warnings, fig = checks(problem, SamplerSettings(**HEALTHY))
    assert warnings == [], (warnings, fig)
    assert (fig["ebfmi"] > 0.6).all() and (np.abs(fig["accept"] - 0.8) < 0.1).all(), fig


@pytest.mark.parametrize("kernel", ["hmc", "mala"])
def test_collapsed_step_warns(problem, kernel):
    # The metric says the posterior is 100 times wider than it is: the adapted step
    # shrinks about a hundredfold to keep the acceptance.
    warnings, fig = checks(problem, SamplerSettings(**dict(HEALTHY, kernel=kernel)), metric_scale=1e-4)
    assert (fig["step_ratio"] < 0.1).all(), fig
    assert any("adapted step collapsed" in w for w in warnings), warnings


def test_acceptance_far_from_target_warns(problem):
    # No warm-up (so no adaptation) and a step near the leapfrog's stability limit: most
    # transitions are rejected.
    settings = SamplerSettings(**dict(HEALTHY, hmc_warmup=0, hmc_step=1.7))
    warnings, fig = checks(problem, settings)
    assert (fig["accept"] < 0.5).all(), fig
    assert any("far from the target 0.8" in w for w in warnings), warnings
    assert not any("collapsed" in w for w in warnings), warnings


def test_low_ebfmi_warns(problem):
    # A chain started far out in the tail, with a metric that says the posterior is 100
    # times narrower than it is and a warm-up too short to widen the step: it crawls
    # down through the energy levels during the whole recording, so the energy varies
    # far more over the recording than from one transition to the next.
    settings = SamplerSettings(**dict(HEALTHY, hmc_warmup=20, hmc_step=0.2))
    warnings, fig = checks(problem, settings, metric_scale=1e4, shift=10.0)
    assert (fig["ebfmi"] < EBFMI_MIN).all(), fig
    assert any("E-BFMI" in w for w in warnings), warnings


def test_divergent_transitions_warn(problem):
    # No warm-up and a step past the leapfrog's stability limit (2, in the coordinates
    # the mass matrix, the posterior's own Hessian here, whitens): the energy error grows
    # by a factor of about 2.4^2 per leapfrog step, past 1,000 within the 8 steps.
    settings = SamplerSettings(**dict(HEALTHY, hmc_warmup=0, hmc_step=2.2, hmc_leapfrog=8))
    warnings, fig = checks(problem, settings)
    div = fig["diverging"]
    assert (div[:, 0] > 0.5 * div[:, 1]).all(), div
    text = [w for w in warnings if "divergent transitions" in w]
    assert len(text) == 1, warnings
    assert f"chain(s) [0, 1] ({div[0, 0]:,} of {RECORD:,}, {div[1, 0]:,} of {RECORD:,} kept draws" in text[0]


def test_energy_sums_reproduce_arviz_bfmi(problem):
    # The kernel's running sums (the jitted update every recorded transition makes) give
    # ArviZ's E-BFMI of the whole series; transitions before record_from are left out.
    rng = np.random.default_rng(0)
    series = np.cumsum(rng.normal(size=500)) + rng.normal(size=500)
    state = KERNELS["hmc"].init(problem, SamplerSettings(**HEALTHY))
    rec = namedtuple("Rec", "record_from")(100)
    for s, h in enumerate(series):
        problem.model.kernels.hmc_energy(state, rec, s, h)
    assert state.energy[0] == 400
    assert ebfmi(state.energy) == pytest.approx(float(az.bfmi(series[100:][None, :])[0]), rel=1e-12)


def test_checks_name_the_chains():
    w = kernel_warnings("hmc", 0.2, 0.8, [0.19, 0.001], [0.79, 0.4], [[10, 0, 9, 0, 1000], [10, 0, 900, 0, 10]])
    assert len(w) == 3
    assert "collapsed to [0.005] of its initial 0.2 in chain(s) [1]" in w[0]
    assert "acceptance while recording [0.4] in chain(s) [1]" in w[1]
    assert "E-BFMI [0.009] in chain(s) [0]" in w[2]
    w = kernel_warnings("hmc", 0.2, 0.8, [0.19, 0.18], [0.79, 0.8], None, [(0, 400), (3, 400)])
    assert len(w) == 1 and "divergent transitions while recording in chain(s) [1] (3 of 400 kept draws" in w[0]
    assert kernel_warnings("metropolis", 0.5, 0.4, None, [0.41, 0.38], None) == []
    assert "acceptance" in kernel_warnings("metropolis", 0.5, 0.4, None, [0.41, np.nan], None)[0]
