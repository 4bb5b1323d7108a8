"""Kernel: preconditioned MALA, the Metropolis-adjusted Langevin algorithm with the
Gauss-Newton mass matrix of :mod:`depi.kernels.hmc` (templates: see :mod:`depi._jit`).

One transition is one leapfrog step: the Langevin proposal

    z' = z - (eps^2 / 2) H^{-1} dA0/dz + eps L^{-T} xi,   xi ~ N(0, I),   H = L L^T,

accepted with the Metropolis-Hastings test, which for one leapfrog step is exactly the
HMC energy test, so the transition is :func:`depi.kernels.hmc.hmc_transition` with
``n_leap = 1`` (a MALA chain equals an HMC chain with ``hmc_leapfrog: 1``, tested).
It shares the HMC settings (``hmc_warmup``, ``hmc_step``, ``hmc_jitter``,
``hmc_adapt_every``, ``hmc_target_accept``) except ``hmc_leapfrog`` (which still sets
the seeding relaxations' tempered HMC transitions, :mod:`depi.burnin`), and has its own
state (its own step and mass matrix) under its own name in the chain state and the
checkpoint. A transition costs one gradient where HMC's costs ``hmc_leapfrog``; the
diffusive moves need more of them for the same distance. It records HMC's per-draw
energy and divergence flag (:mod:`depi.kernels.hmc`).
"""

from depi.kernels import hmc
from depi.kernels.hmc import (
    DIMS,
    State,
    end_adaptation,
    find_step,
    hmc_adapt,
    hmc_energy,
    hmc_start,
    hmc_transition,
    hmc_workspace,
    init,
    restart_adaptation,
    schedule,
    tuning,
)
from depi.kernels.record import count_whole_move, record_energy, record_step

NAME = "mala"
TEMPLATES = ("mala_run",)
PRECONDITIONED = True
#: What the sampler builds when the phase starts: the Gauss-Newton Hessian's factor
#: (:func:`depi.burnin.preconditioner`).
MASS_MATRIX = "factor"
#: Runtime estimate (workflow/rules/common.smk): one leapfrog step per transition at
#: the HMC kernel's cost per step (:func:`depi.kernels.hmc.leapfrog_seconds`).
NS_PER_SITE_STEP = hmc.NS_PER_SITE_STEP

__all__ = ["DIMS", "MASS_MATRIX", "NAME", "NS_PER_SITE_STEP", "PRECONDITIONED", "TEMPLATES", "State", "describe", "end_adaptation",
           "find_step", "init", "preconditioned_rows", "restart_adaptation", "run", "schedule", "transition_seconds",
           "tuning"]


def describe(settings) -> str:
    """This kernel and its settings in a sentence (the report's front page, :mod:`depi.frontpage`)."""
    return "MALA (preconditioned Langevin: HMC's transition with one leapfrog step), " + hmc.gradient_settings(
        settings, 1)


def transition_seconds(settings, sites: int, D: int) -> float:
    """Runtime estimate of one transition (one leapfrog step) over ``sites`` path values."""
    return hmc.leapfrog_seconds(sites, D)


def preconditioned_rows(target) -> int:
    """The mass matrix covers the whole window (MALA samples the tail in the state coordinates)."""
    return target.mask.shape[0]


def run(kernels, target, settings, sched, path, params, state, rng, s0, n, rec) -> None:
    """Transitions s0 .. s0 + n - 1 of one phase, in place."""
    kernels.mala_run(path, params, state, target, sched, hmc.leapfrog(settings, 1), rng, s0, n, rec)


def mala_run(path, params, state, target, sched, leap, rng, s0, n_iter, rec):
    """Transitions s0 .. s0 + n_iter - 1, recorded, in place."""
    m1, D = path.shape
    work = hmc_workspace(m1, D, params.shape[0], target.reads.shape[1], state.band, state.border)
    hmc_start(path, params, target, work)
    for s in range(s0, s0 + n_iter):
        accepted, diverging, alpha = hmc_transition(path, params, state, target, leap, rng, work)
        count_whole_move(rec.acc_window, accepted)
        hmc_adapt(state, sched, s, accepted, alpha, leap.max_step)
        hmc_energy(state, rec, s, work[14][1])
        record_energy(rec, s, work[14][1], diverging)
        record_step(rec, s, 1.0, path, params, target, work[2], work[3], False)
