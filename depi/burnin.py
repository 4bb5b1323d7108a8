"""Burn-in pieces beyond the Metropolis schedule: seeding a chain from relaxations of A0,
and the Gauss-Newton preconditioner (mass matrix) of the HMC kernel.

Seeding (``burnin: relax``): the action landscape has a few minima (the paper's Figure
1), and a chain annealed by single-site moves can settle in a wrong one. Each chain
instead relaxes A0 from ``relax_starts`` random paths of its own, each in Rf-annealing
steps beta = beta0 .. 1 (a path fitting the data loosely first, the dynamics enforced
gradually; this reaches the lowest minimum from far more starts than relaxing at
beta = 1 directly), and starts sampling from the lowest minimum found. Only the chain's
start depends on this; the recorded samples come from the fixed kernel afterwards, so
the sampler stays exact. Chains seed independently, so chains that disagree still show
up in R-hat and in their action levels.
"""

from __future__ import annotations

import logging

import numpy as np

from depi.kernels.banded import bordered_cholesky
from depi.landscape import relax
from depi.problem import Problem

log = logging.getLogger("depi")


def seed_by_relaxation(problem: Problem, settings, rng: np.random.Generator):
    """(path, params, actions): the lowest of ``settings.relax_starts`` relaxations, each
    from a :func:`depi.sampler.random_start` drawn from ``rng``, and every final A0."""
    from depi.sampler import random_start

    betas = np.geomspace(float(settings.beta0), 1.0, int(settings.relax_ladder))
    best, actions = None, []
    for i in range(settings.relax_starts):
        path, params = random_start(problem, rng)
        for beta in betas:
            r = relax(problem, path, params, method="lbfgs", gtol=float(settings.relax_gtol), beta=float(beta))
            path, params = r.path, r.params
        actions.append(r.action)
        log.info("relaxation %d/%d: A0 = %.2f (%d evaluations at the last step)", i + 1, settings.relax_starts,
                 r.action, r.evaluations)  # fmt: skip
        if best is None or r.action < best.action:
            best = r
    log.info("seeded from the lowest of %d relaxations: A0 = %.2f (all: %s)", len(actions), best.action,
             np.round(np.sort(actions), 1).tolist())  # fmt: skip
    return best.path, best.params, np.array(actions)


def gauss_newton_factor(problem: Problem, path, params, ridge: float = 0.0):
    """(band, border): the bordered band Cholesky factor (:mod:`depi.kernels.banded`) of
    the Gauss-Newton Hessian of A0 at (path, params)."""
    N, D, K = (problem.m + 1) * problem.D, problem.D, problem.K
    band = np.zeros((N, 2 * D))
    border = np.zeros((N + K, K))
    C = np.zeros((K, K))
    problem.model.kernels.gauss_newton(
        problem.check_path(path), problem.check_params(params), problem.y0, problem.obs.mask, problem.reads,
        problem.Rm, problem.Rf, 0.5 * problem.dt, problem.kind, float(ridge), band, border, C,
    )  # fmt: skip
    try:
        bordered_cholesky(band, border, C)
    except ValueError:
        raise ValueError(
            "HMC preconditioner: the Gauss-Newton Hessian of A0 is singular here (is some component or parameter "
            "not constrained by the data and the model?); use kernel: metropolis"
        ) from None
    return band, border


def preconditioner(problem: Problem, path, params, settings):
    """The HMC mass matrix's factor for a chain at (path, params): the Gauss-Newton
    Hessian at the minimum of A0 nearest to the chain's state (relaxed by L-BFGS-B;
    the chain itself stays where it is)."""
    r = relax(problem, path, params, method="lbfgs", gtol=float(settings.relax_gtol))
    log.info("HMC preconditioner: Gauss-Newton Hessian at the nearby minimum A0 = %.2f", r.action)
    return gauss_newton_factor(problem, r.path, r.params)
