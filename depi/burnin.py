"""Burn-in pieces beyond the Metropolis schedule: seeding a chain from relaxations of A0,
and the Gauss-Newton preconditioner (mass matrix) of the gradient kernels (HMC, MALA).

Seeding (``burnin: relax``): the action landscape has a few minima (the paper's Figure
1), and a chain annealed by single-site moves can settle in a wrong one. Each chain
instead makes ``relax_starts`` annealed relaxations from random paths of its own and
starts sampling from the lowest minimum found. One annealed relaxation climbs a ladder
of ``relax_ladder`` values beta = beta0 .. 1 of Rf -> beta Rf (a path fitting the data
loosely first, the dynamics enforced gradually); at each it makes ``relax_transitions``
HMC transitions at that beta (with that beta's Gauss-Newton preconditioner, its step
adapted), so the path can still hop between the shallow basins of the tempered action;
at beta = 1 ``relax_method`` (L-BFGS-B, or damped Gauss-Newton) takes it to the minimum. With ``relax_transitions: 0`` each step
is a deterministic L-BFGS-B relaxation instead; measured on 11 twin data sets, that
reaches the lowest minimum from far fewer starts on some (README: Sampling). With
``relax_splice`` (and more components than it), one more relaxation starts from a path
spliced from the others tile by tile (:func:`splice`): on a large system no single
relaxation is right everywhere, but each tile is right in some (README: Seeding at large D).

Only the chain's start depends on this; the recorded samples come from the fixed kernel
afterwards, so the sampler stays exact. Chains seed independently, so chains that
disagree still show up in R-hat and in their action levels. For the chain's recording a
:class:`Seeding` keeps every relaxation's path after each step; keeping it draws
nothing from the generator and changes nothing the chain does.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from depi.gauss_newton import factor, gauss_newton_factor, gauss_newton_matrix, mass_matrix, to_band
from depi.kernels import hmc
from depi.kernels.common import Schedule
from depi.kernels.tail import head_rows
from depi.problem import Problem, random_start
from depi.relax import relax
from depi.schedule import splices

log = logging.getLogger("depi")


def ladder(settings) -> np.ndarray:
    """(relax_ladder,) the betas of a seeding relaxation's rungs, beta0 .. 1."""
    return np.geomspace(float(settings.beta0), 1.0, int(settings.relax_ladder))


@dataclass
class Seeding:
    """The seeding relaxations step by step (for the chain's recording). Step 0 is a
    relaxation's random start, step k = 1..L its state after rung k of the ladder (at
    ``beta[k]``), step L+1 after the final relaxation at beta = 1, whose A0 decides
    which relaxation the chain starts from (``winner``, the first of the lowest).

    beta : (L+2,) float64, nan at step 0; path : (R, L+2, m+1, D) float64;
    params : (R, L+2, K); action : (R, L+2) A0 at beta = 1; R = ``relax_starts``, plus
    one where the seeding splices (:func:`splices`): row ``splice``, the spliced start
    at steps 0..L and its relaxation at step L+1 (nan where there was nothing to
    splice); L = ``relax_ladder``.
    """

    beta: np.ndarray
    path: np.ndarray
    params: np.ndarray
    action: np.ndarray
    winner: int = -1
    splice: int = -1

    @classmethod
    def allocate(cls, problem: Problem, settings) -> Seeding:
        spliced = splices(problem.D, settings)
        R, S = int(settings.relax_starts) + spliced, int(settings.relax_ladder) + 2
        beta = np.concatenate([[np.nan], ladder(settings), [1.0]])
        return cls(beta, np.zeros((R, S, problem.m + 1, problem.D)), np.zeros((R, S, problem.K)), np.zeros((R, S)),
                   splice=R - 1 if spliced else -1)  # fmt: skip

    def keep(self, problem: Problem, i: int, step: int, path, params) -> None:
        self.path[i, step] = path
        self.params[i, step] = params
        self.action[i, step] = problem.action(path, params)


def seed_by_relaxation(problem: Problem, settings, rng: np.random.Generator, seeding: Seeding | None = None):
    """(path, params, actions): the lowest of ``settings.relax_starts`` annealed
    relaxations, each from a :func:`depi.sampler.random_start` drawn from ``rng`` (which
    also drives the HMC transitions), and every final A0. ``seeding`` (from
    :meth:`Seeding.allocate`; None keeps nothing) is filled with every step.

    Where the window runs past the last observation (rows n0 + 1 .. m unobserved), the
    relaxations are of the head (rows 0 .. n0) alone, and the tail is its forecast: the
    trapezoidal steps solved with every residual g(n) = 0 (:func:`extend_by_forecast`).
    That is the exact minimum over the tail for the head's minimum (the tail's terms of
    A0 are sums of squares that this makes 0), found without optimising a long stretch
    the data do not constrain (L-BFGS-B crawls there); ``seeding`` keeps each step's head
    extended the same way."""
    rows = head_rows(problem.target.mask)
    if rows < problem.m + 1:
        head = problem.head(rows)
        kept = None if seeding is None else Seeding.allocate(head, settings)
        head_path, params, actions = seed_by_relaxation(head, settings, rng, kept)
        if seeding is not None:
            seeding.winner = kept.winner
            for i, step in np.ndindex(kept.action.shape):
                try:
                    full = extend_by_forecast(problem, kept.path[i, step], kept.params[i, step])
                except ValueError:  # a random start the forecast cannot continue: a gap, A0 unknown
                    seeding.path[i, step, :rows], seeding.path[i, step, rows:] = kept.path[i, step], np.nan
                    seeding.params[i, step], seeding.action[i, step] = kept.params[i, step], np.nan
                    continue
                seeding.keep(problem, i, step, full, kept.params[i, step])
        return extend_by_forecast(problem, head_path, params), params, actions
    betas = ladder(settings)
    best, actions, finals = None, [], []
    for i in range(settings.relax_starts):
        path, params = random_start(problem, rng)
        if seeding is not None:
            seeding.keep(problem, i, 0, path, params)
        step = np.full(1, float(settings.hmc_step))
        for k, beta in enumerate(betas, start=1):
            if settings.relax_transitions > 0:
                hmc_transitions(problem, beta, path, params, rng, step, settings.relax_transitions, settings)
            else:
                r = relax(problem, path, params, method=settings.relax_method, gtol=float(settings.relax_gtol),
                          beta=float(beta))  # fmt: skip
                path, params = r.path, r.params
            if seeding is not None:
                seeding.keep(problem, i, k, path, params)
        r = relax(problem, path, params, method=settings.relax_method, gtol=float(settings.relax_gtol))
        actions.append(r.action)
        log.info("relaxation %d/%d: A0 = %.2f", i + 1, settings.relax_starts, r.action)
        if seeding is not None:
            seeding.keep(problem, i, len(betas) + 1, r.path, r.params)
        finals.append(r)
        if best is None or r.action < best.action:
            best = r
            if seeding is not None:
                seeding.winner = i
    spliced = splice(problem, finals, int(settings.relax_splice), int(settings.relax_splice_rows))
    if spliced is None and seeding is not None and seeding.splice >= 0:
        seeding.path[seeding.splice], seeding.params[seeding.splice], seeding.action[seeding.splice] = np.nan, np.nan, np.nan
    if spliced is not None:
        i = settings.relax_starts
        if seeding is not None:
            for k in range(len(betas) + 1):
                seeding.keep(problem, i, k, *spliced)
        r = relax(problem, *spliced, method=settings.relax_method, gtol=float(settings.relax_gtol))
        actions.append(r.action)
        log.info("relaxation of the splice (each tile of %d components from the relaxation lowest there): A0 = %.2f",
                 settings.relax_splice, r.action)  # fmt: skip
        if seeding is not None:
            seeding.keep(problem, i, len(betas) + 1, r.path, r.params)
        if r.action < best.action:
            best = r
            if seeding is not None:
                seeding.winner = i
    log.info("seeded from the lowest of %d relaxations: A0 = %.2f (all: %s)", len(actions), best.action,
             np.round(np.sort(actions), 1).tolist())  # fmt: skip
    return best.path, best.params, np.array(actions)


def splice(problem: Problem, relaxations, width: int, rows: int = 0):
    """(path, params): a start assembled from relaxed paths, or None where there is nothing
    to splice. The window is cut into tiles of ``rows`` rows (0: all of them) by ``width``
    components (rows 0..rows-1, rows..; components 0..width-1, width..2 width-1, ...),
    and each tile is the path of the relaxation whose terms of A0 there
    (:meth:`depi.problem.Problem.site_terms`: the tile's measurement terms and its
    residuals' model terms) add up lowest; the parameters are the lowest relaxation's.

    A wrong minimum of a large locally coupled system (Lorenz96 at D = 200) is wrong on a
    few stretches of components and times and right elsewhere, and independent starts go
    wrong in different places, so that every tile is right in some relaxation is far
    likelier than that one relaxation is right everywhere. None when ``width`` is 0 or at
    least D (with ``rows`` 0), with fewer than two relaxations, or when the lowest
    relaxation is lowest on every tile (the splice would be that relaxation)."""
    m1, D = problem.m + 1, problem.D
    rows = m1 if rows <= 0 else int(rows)
    if width <= 0 or (width >= D and rows >= m1) or len(relaxations) < 2:
        return None
    lowest = min(range(len(relaxations)), key=lambda i: relaxations[i].action)
    terms = np.array([problem.site_terms(r.path, r.params) for r in relaxations])
    path = relaxations[lowest].path.copy()
    spliced = False
    for n0 in range(0, m1, rows):
        for a0 in range(0, D, width):
            tile = (slice(n0, min(n0 + rows, m1)), slice(a0, min(a0 + width, D)))
            j = int(np.argmin(terms[:, tile[0], tile[1]].sum(axis=(1, 2))))
            if j != lowest:
                path[tile] = relaxations[j].path[tile]
                spliced = True
    return (path, relaxations[lowest].params.copy()) if spliced else None


def extend_by_forecast(problem: Problem, head_path, params) -> np.ndarray:
    """The whole window's path from its first rows ``head_path``: each later row solved
    from the trapezoidal step with g = 0 (:func:`depi.kernels.tail.tail_solve`)."""
    head_path = np.asarray(head_path, dtype=np.float64)
    n0 = head_path.shape[0] - 1
    path = np.zeros((problem.m + 1, problem.D))
    path[: n0 + 1] = head_path
    k = problem.model.kernels
    ws = k.tail_workspace(problem.D, problem.target.reads.shape[1], problem.K)
    L = k.tail_solve(path, np.asarray(params, dtype=np.float64), problem.target, n0, np.zeros((problem.m - n0, problem.D)), ws)
    if not np.isfinite(L):
        raise ValueError("seeding: the forecast past the last observation did not converge (the trapezoidal step has "
                         "no solution near the explicit step; is dt too large for the model?)")
    return path


def hmc_transitions(problem: Problem, beta: float, path, params, rng, step, n: int, settings) -> None:
    """``n`` HMC transitions at Rf -> beta Rf from (path, params), in place, preconditioned
    at the start and adapting ``step[0]`` every ``hmc_adapt_every`` (the windowed rule: the
    step carries from rung to rung; nothing recorded)."""
    target = problem.target._replace(Rf=beta * problem.target.Rf)
    band, border = mass_matrix(*gauss_newton_factor(problem, path, params, beta=beta,
                                                      drop=float(settings.hmc_factor_drop)))
    state = hmc.init(problem, settings)._replace(step=step, band=band, border=border)
    sched = Schedule(0, 1.0, 0, True, settings.hmc_adapt_every, float(settings.adapt_gain),
                     float(settings.hmc_target_accept), False)  # fmt: skip
    problem.model.kernels.hmc_advance(path, params, state, target, sched, hmc.leapfrog(settings, settings.hmc_leapfrog),
                                      rng, int(n))  # fmt: skip


def preconditioner(problem: Problem, path, params, settings, rows: int | None = None):
    """(band, border, centre): the HMC mass matrix's factor for a chain at (path, params),
    the Gauss-Newton Hessian at the minimum of A0 nearest to the chain's state (relaxed by
    ``relax_method``; the chain itself stays where it is), and that minimum in z's order
    (:func:`flat`, the split integrator's centre); with ``rows``, of the problem on the
    path's first rows alone (:meth:`depi.problem.Problem.head`: the head before an
    unobserved tail)."""
    head, r = nearby_minimum(problem, path, params, settings, rows)
    drop = float(settings.hmc_factor_drop)
    return (*mass_matrix(*gauss_newton_factor(head, r.path, r.params, drop=drop)), flat(head, r.path, r.params))


def hessian_preconditioner(problem: Problem, path, params, settings, rows: int | None = None):
    """(band, border, centre) as :func:`preconditioner`, but the Gauss-Newton Hessian itself
    (:func:`depi.gauss_newton.gauss_newton_matrix` storage, not factored): for a kernel
    that factors parts of it (``MASS_MATRIX = "hessian"``: :mod:`depi.kernels.blocks`)."""
    head, r = nearby_minimum(problem, path, params, settings, rows)
    return (*gauss_newton_matrix(head, r.path, r.params), flat(head, r.path, r.params))


def nearby_minimum(problem: Problem, path, params, settings, rows: int | None = None):
    """(head, r): the problem on the path's first ``rows`` rows (all by default) and the
    minimum of its A0 nearest to (path, params) (:func:`depi.relax.relax` by
    ``relax_method``), where a gradient kernel's mass matrix is made."""
    rows = problem.m + 1 if rows is None else int(rows)
    head = problem.head(rows)
    r = relax(head, np.asarray(path)[:rows], params, method=settings.relax_method, gtol=float(settings.relax_gtol))
    where = "" if rows == problem.m + 1 else f" (rows 0..{rows - 1}; the rest is the unobserved tail)"
    log.info("%s preconditioner: Gauss-Newton Hessian at the nearby minimum A0 = %.2f%s", settings.kernel.upper(),
             r.action, where)  # fmt: skip
    return head, r


def flat(problem: Problem, path, params) -> np.ndarray:
    """(path, params) as the gradient kernels' flat z: time-major, the components within a
    row in the band's order (:attr:`depi.kernels.common.Target.order`), the parameters last."""
    z = np.empty(path.shape[0] * path.shape[1] + len(params))
    z[to_band(problem)] = np.concatenate([np.asarray(path, dtype=float).ravel(), np.asarray(params, dtype=float)])
    return z


def add_to_metric(problem: Problem, path, params, state, rows: int):
    """A gradient kernel's ``state`` with the Gauss-Newton Hessian at the chain's (path,
    params) added to its warm-up sum (``hmc_metric_states``; of the first ``rows`` rows, as
    :func:`preconditioner`)."""
    head = problem.head(rows)
    band, border = gauss_newton_matrix(head, np.asarray(path)[:rows], params)
    centre = flat(head, np.asarray(path)[:rows], params)
    if state.metric_count[0] > 0:
        band += state.metric_band
        border += state.metric_border
        centre += state.metric_centre
    return state._replace(metric_band=band, metric_border=border, metric_count=state.metric_count + 1,
                          metric_centre=centre)  # fmt: skip


def averaged_preconditioner(state, problem: Problem, settings):
    """``state`` with its mass matrix made from the warm-up's sum (:func:`add_to_metric`):
    the factor of the average of the Gauss-Newton Hessians at the chain's states, centred
    (the split integrator's z*) at the average of those states, the sums emptied."""
    averaged = averaged_hessian(state, problem, settings)
    band, border = mass_matrix(*factor(averaged.band, averaged.border, drop=float(settings.hmc_factor_drop),
                                       period=problem.D))  # fmt: skip
    return averaged._replace(band=band, border=border)


def averaged_hessian(state, problem: Problem, settings):
    """``state`` with the average of the warm-up's Gauss-Newton Hessians itself, not
    factored (for a kernel that keeps the Hessian, ``MASS_MATRIX = "hessian"``), centred at
    the average of their states, the sums emptied."""
    n = int(state.metric_count[0])
    log.info("%s mass matrix: the Gauss-Newton Hessian averaged over %d states of the warm-up",
             settings.kernel.upper(), n)  # fmt: skip
    return state._replace(band=state.metric_band / n, border=state.metric_border / n,
                          centre=state.metric_centre / n, metric_band=np.zeros((0, 0)),
                          metric_border=np.zeros((0, 0)), metric_count=np.zeros(1, np.int64),
                          metric_centre=np.zeros(0))  # fmt: skip
