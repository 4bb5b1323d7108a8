"""Kernel: HMC in time blocks, and the parameters with the path carried along (templates: see
:mod:`depi._jit`).

Whole-window HMC's leapfrog step must shrink as the window grows (its energy error adds
up over all N values), so its cost per effective draw grows faster than m (README:
Scaling). Given its neighbours x(a - 1) and x(b) and the parameters, the path's rows
[a, b) have a conditional of their own, which only the measurement terms at those rows
and the residuals g(a - 1) .. g(b - 1) touch. One sweep of this kernel is:

1. the parameters with the path carried along: in the coordinates (u, p), u = path - V p
   with V = -A^-1 B the path's regression on p in the Gauss-Newton Hessian [[A, B],
   [B^T, C]] (a linear map of unit Jacobian), one HMC transition of p given u
   (:func:`param_move`: a step dp moves the path by V dp), with the marginal precision
   S = C - B^T A^-1 B as its mass matrix, :data:`PARAM_LEAPFROG` leapfrog steps, its step
   adapted in warm-up by dual averaging. On a Gaussian posterior u and p are independent,
   so p mixes as if the path were integrated out; drawing p given the path instead (the
   prototype) left Lorenz96's f with a lag-1 autocorrelation of 0.6-0.7;
2. a partition of the rows 0..m into blocks of ``blocks_rows`` rows, shifted by
   j ``blocks_rows`` / ``blocks_offsets`` rows for a j drawn at random each sweep (so
   that no block boundary stays put; a fixed boundary left the values beside it
   narrower in the prototype, README);
3. one HMC transition of every block given the rest, in turn from the first: its
   potential is A0 of the sub-window [a - 1, b + 1) alone (:func:`block_target`: the
   terms the block touches, and its neighbours' measurement terms, constant here), its
   mass matrix the principal submatrix of the Gauss-Newton Hessian over its rows
   (band-Cholesky-factored once; with ``hmc_factor_drop``, with the gap of
   :func:`depi.gauss_newton.factor`), integration time ``hmc_trajectory`` (or
   ``hmc_leapfrog`` steps), the step eps0 drawn in eps0 (1 +- ``hmc_jitter``) each sweep,
   one eps0 for every block, adapted in warm-up by dual averaging on the blocks' mean
   acceptance probability.

The step a block needs depends on its own size, not the window's, so the leapfrog steps
and the effective draws per sweep stay put as m grows, and a sweep's work (each block's
gradients and solves over its own rows, whose factor stays in the cache through its
trajectory, and the parameters' move's gradients over the window) is linear in m.

Each move is an HMC transition that leaves its own conditional invariant, and the
partition is drawn independently of the state, so the sweep leaves exp(-A0) invariant.
Kernel state (:class:`State`): the two steps and their dual averaging, and the
Gauss-Newton Hessian itself (band and border, not factored) at the minimum nearest the
chain when the kernel's phase starts (or averaged over warm-up states, ``hmc_metric_states``),
from which every partition's block factors are made when a run starts (:func:`factors`,
kept for the Hessian's next runs in this process). Fixed after the warm-up, so the
recorded chain is an exact MCMC method. Parameters stay within their bounds: a parameter
trajectory leaving them is rejected. Divergence: a block's (or the parameters') energy
error above :data:`depi.kernels.hmc.MAX_DELTA_H` or not finite.
"""

from __future__ import annotations

import hashlib
from typing import NamedTuple

import numpy as np

from depi.kernels import banded, hmc
from depi.kernels.action import gradient_into
from depi.kernels.banded import (
    Layout,
    band_cholesky,
    band_solve_lower,
    band_solve_upper,
    column_scale,
    columns,
    gap,
    kept_band,
    rows_backward,
)
from depi.kernels.common import Target
from depi.kernels.hmc import MAX_DELTA_H, dual_average, leapfrog_steps, schedule
from depi.kernels.record import record_energy, record_step
from depi.kernels.tail import head_rows

__all__ = ["DIMS", "Factors", "MASS_MATRIX", "NAME", "NS_PER_SITE_STEP", "PRECONDITIONED", "TEMPLATES", "State",
           "describe", "end_adaptation", "factors", "find_step", "init", "past_the_data", "preconditioned_rows",
           "restart_adaptation", "run", "schedule", "transition_seconds", "tuning"]

NAME = "blocks"
TEMPLATES = ("block_target", "lower_solve", "upper_solve", "along", "param_move", "block_move", "blocks_run")
PRECONDITIONED = True
#: What the sampler builds when the kernel's phase starts: the Gauss-Newton Hessian itself
#: (:func:`depi.burnin.hessian_preconditioner`), whose blocks :func:`factors` factors.
MASS_MATRIX = "hessian"
#: Runtime estimate: HMC's per value and leapfrog step (:func:`transition_seconds`).
NS_PER_SITE_STEP = hmc.NS_PER_SITE_STEP
#: The parameters' move: its leapfrog steps (a fixed count, so that its acceptance falls
#: steadily as its step grows and dual averaging finds the target) and its initial step
#: (three steps of 0.5 turn a Gaussian whose precision is the mass matrix by about 1.5
#: radians, nearly the quarter turn that would make an exact draw).
PARAM_LEAPFROG = 3
PARAM_STEP = 0.5


class State(NamedTuple):
    """The block kernel's own part of the chain state."""

    step: np.ndarray  # (1,) eps0 of the blocks' leapfrog
    dual: np.ndarray  # (4,) its dual averaging (t, H-bar, x-bar, mu)
    pstep: np.ndarray  # (1,) the parameters' leapfrog step
    pdual: np.ndarray  # (4,) its dual averaging
    band: np.ndarray  # (N, w + 1) the Gauss-Newton Hessian's lower band, not factored (empty until its phase starts)
    border: np.ndarray  # (N + K, K) its border: B in the first N rows, C in the last K
    centre: np.ndarray  # (N + K,) the point it was made at, in the band's order
    metric_band: np.ndarray  # the warm-up's sums (hmc_metric_states, depi.burnin.add_to_metric)
    metric_border: np.ndarray
    metric_count: np.ndarray
    metric_centre: np.ndarray


DIMS = {"step": ("scalar",), "dual": ("dual_averaging",), "pstep": ("scalar",), "pdual": ("dual_averaging",),
        "band": ("site", "band"), "border": ("site_or_parameter", "parameter"), "centre": ("site_or_parameter",),
        "metric_band": ("site", "band"), "metric_border": ("site_or_parameter", "parameter"),
        "metric_count": ("scalar",), "metric_centre": ("site_or_parameter",)}  # fmt: skip


def past_the_data(mask) -> tuple[int, int]:
    """(rows of the window after its last observation, the largest gap between two observed
    rows before it): a window running past its data by more than any gap in it is a
    forecast window, which this kernel cannot sample (:func:`init`)."""
    gaps = np.diff(np.flatnonzero(np.asarray(mask).any(axis=1)))
    return int(mask.shape[0] - head_rows(mask)), int(gaps.max()) if gaps.size else 0


def init(problem, settings) -> State:
    """eps0 = ``hmc_step``, the parameters' step :data:`PARAM_STEP`; the Hessian is made
    when the kernel's phase starts. Refuses a window that runs past its data
    (:func:`past_the_data`): the blocks move in the state coordinates, where the
    unobserved tail's conditional is the model's own noisy continuation, which they do not
    mix (the prediction experiment: step 0.017, 140 leapfrog steps per block, a third of
    the sweeps divergent, ESS 2.7 of 20,000; README: Scaling, the time blocks); kernel hmc
    samples that tail in its model-error coordinates."""
    tail, gap_rows = past_the_data(problem.obs.mask)
    if tail > max(gap_rows, 1):
        last = problem.obs.mask.shape[0] - 1 - tail
        raise ValueError(f"kernel: blocks cannot sample a window that runs past its data: its last {tail} rows "
                         f"(after the last observation, n = {last}) are unobserved, more than any gap between "
                         f"observations ({gap_rows} rows); use kernel: hmc, which samples such a tail in its "
                         "model-error coordinates")  # fmt: skip
    return State(np.full(1, float(settings.hmc_step)), np.zeros(4), np.full(1, PARAM_STEP), np.zeros(4),
                 np.zeros((0, 0)), np.zeros((0, 0)), np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)),
                 np.zeros(1, np.int64), np.zeros(0))  # fmt: skip


def find_step(problem, settings, path, params, state: State, rng, rows: int) -> None:
    """Nothing: dual averaging starts from ``hmc_step`` (the block's step does not depend
    on the window's size)."""


def end_adaptation(state: State) -> State:
    """At the warm-up's end: both steps at their dual averaging's averaged value."""
    step = np.full(1, float(np.exp(state.dual[2]))) if state.dual[0] > 0 else state.step
    pstep = np.full(1, float(np.exp(state.pdual[2]))) if state.pdual[0] > 0 else state.pstep
    return state._replace(step=step, pstep=pstep)


def restart_adaptation(state: State) -> State:
    """Dual averaging afresh from the averaged steps (where the Hessian is remade)."""
    return end_adaptation(state)._replace(dual=np.zeros(4), pdual=np.zeros(4))


def tuning(settings, state: State) -> dict:
    """What the diagnostics check (no energy: a sweep has no one Hamiltonian)."""
    return {"initial_step": float(settings.hmc_step), "target_accept": float(settings.hmc_target_accept),
            "step": float(state.step[0]), "energy": None}  # fmt: skip


def describe(settings) -> str:
    """This kernel and its settings in a sentence (the report's front page)."""
    steps = (f"ceil({settings.hmc_trajectory:g} / eps0) leapfrog steps (integration time {settings.hmc_trajectory:g})"
             if settings.hmc_trajectory > 0 else f"{settings.hmc_leapfrog} leapfrog steps")
    return (f"HMC in time blocks: each sweep the parameters with the path carried along its regression on them "
            f"(one HMC transition, the Gauss-Newton Hessian's marginal precision of the parameters as its mass "
            f"matrix), then every block of {settings.blocks_rows} rows given "
            f"its neighbours (the boundaries shifted by one of {settings.blocks_offsets} offsets drawn at random; "
            f"each block in turn with its own Metropolis test), {steps}, the mass matrix "
            "the block's part of the Gauss-Newton Hessian at the minimum nearest the chain when the kernel's phase "
            f"starts; eps0 = {settings.hmc_step:g} initially, drawn in eps0 (1 +- {settings.hmc_jitter:g}), adapted "
            f"in the warm-up by dual averaging towards acceptance {settings.hmc_target_accept:g}, frozen while "
            "recording")  # fmt: skip


def transition_seconds(settings, sites: int, D: int) -> float:
    """Runtime estimate of one sweep, on the high side: twice HMC's transition over the
    window, and the parameters' move (about four gradients). Measured, a sweep costs 0.2 to
    1 times HMC's transition in the scaling cells (README: Scaling, the time blocks)."""
    return 2.0 * hmc.transition_seconds(settings, sites, D) + 4.0 * sites * NS_PER_SITE_STEP * 1e-9


def preconditioned_rows(target) -> int:
    """The Hessian covers the whole window."""
    return target.mask.shape[0]


def partition_starts(m1: int, rows: int, offsets: int) -> tuple[np.ndarray, np.ndarray]:
    """(starts, counts): row j of ``starts`` (offsets, at most m1 / rows + 2 + 1) holds the
    first rows of partition j's blocks and then m1 (its blocks [starts[i], starts[i + 1])),
    ``counts[j]`` its number of blocks. Partition j's boundaries are at h + i ``rows``
    for h = j ``rows`` // ``offsets``."""
    parts = []
    for j in range(offsets):
        h = (j * rows) // offsets
        s = ([0] if h > 0 else []) + list(range(h, m1, rows))
        parts.append([a for a in s if a < m1] + [m1])
    width = max(len(p) for p in parts)
    starts = np.full((offsets, width), m1, np.int64)
    for j, p in enumerate(parts):
        starts[j, : len(p)] = p
    return starts, np.array([len(p) - 1 for p in parts], np.int64)


class Factors(NamedTuple):
    """The block factors of one Hessian (:func:`factors`)."""

    cols: np.ndarray  # (offsets, N, kept offsets) partition j's factor in the forward solve's layout
    rowb: np.ndarray  # (offsets, N, kept offsets) and in the backward solve's
    near: int  # the layouts keep the band offsets 0..near and far..w
    far: int
    starts: np.ndarray  # (offsets, blocks + 1) int64, :func:`partition_starts`
    counts: np.ndarray  # (offsets,) int64
    V: np.ndarray  # (N, K) the path's regression on the parameters, -A^-1 B (band order)
    Lc: np.ndarray  # (K, K) the parameters' marginal precision S = C - B^T A^-1 B = Lc Lc^T


_FACTORS: dict = {}


def factors(state: State, D: int, rows: int, offsets: int, drop: float = 0.0):
    """:class:`Factors`: per partition (:func:`partition_starts`) the factor of the Hessian's block-diagonal part over its blocks, in the solve layouts
    of :mod:`depi.kernels.banded` (``cols[j]``, ``rowb[j]``, keeping the band offsets
    0..near and far..w), and the lower Cholesky factor ``Lc`` of the parameters' block C.
    With ``drop`` > 0 (``hmc_factor_drop``) every partition's factor leaves out the offsets
    of :func:`depi.kernels.banded.gap` for the largest scale of any of them (the factor of
    another positive definite matrix: each block's HMC stays exact). Made once per
    Hessian and settings in a process (keyed by a hash of its content, so the same numbers
    whichever run made them)."""
    # The key hashes the border and about a thousand of the band's rows, spread over it: the
    # whole band would cost 0.5 s per run call at D = 200, m = 1,280 (428 MB), where a call
    # is a sweep or two. A Hessian is remade from other states everywhere at once, so
    # those rows tell one from another.
    rows_hashed = state.band[:: max(1, state.band.shape[0] // 1024)]
    key = (hashlib.blake2b(np.ascontiguousarray(rows_hashed).tobytes() + state.border.tobytes(),
                           digest_size=16).digest(), state.band.shape, D, rows, offsets, drop,
           banded.FLOAT32_ENTRIES)  # fmt: skip
    if key in _FACTORS:
        return _FACTORS[key]
    band = np.asarray(state.band, dtype=np.float64)
    N, w1 = band.shape
    K = state.border.shape[1]
    m1 = N // D
    starts, counts = partition_starts(m1, rows, offsets)
    i = np.arange(N)
    j = np.arange(w1)
    valid = j[None, :] <= i[:, None]
    other = np.where(valid, i[:, None] - j[None, :], 0)
    Ls = []
    for p in range(offsets):
        block = np.searchsorted(starts[p, : counts[p] + 1], i // D, side="right") - 1
        L = np.where(valid & (block[other] == block[:, None]), band, 0.0)
        band_cholesky(L)
        Ls.append(L)
    kept = gap(np.max([column_scale(L) for L in Ls], axis=0), D, drop) if drop > 0.0 else None
    if kept is not None:
        for L in Ls:
            L[:, kept[0] + 1 : kept[1]] = 0.0
    Ls = [kept_band(L) for L in Ls]  # float32 where large, as the default kernel's (each block's one mass matrix)
    lower = [columns(L) for L in Ls]
    upper = [rows_backward(L) for L in Ls]
    near, far = lower[0].near, lower[0].far
    assert all((c.near, c.far) == (near, far) for c in lower + upper)
    cols = np.stack([c.values for c in lower])
    rowb = np.stack([c.values for c in upper])
    whole = band.copy()
    band_cholesky(whole)
    V = np.zeros((N, K))
    lower_whole, upper_whole = columns(whole), rows_backward(whole)
    for k in range(K):
        x = -np.asarray(state.border[:N, k], dtype=np.float64)
        band_solve_lower(lower_whole, x)
        band_solve_upper(upper_whole, x)
        V[:, k] = x
    S = state.border[N:] + state.border[:N].T @ V
    Lc = np.linalg.cholesky(0.5 * (S + S.T)) if K else np.zeros((0, 0))
    _FACTORS.clear()  # one Hessian at a time: a chain's factors are large
    _FACTORS[key] = out = Factors(cols, rowb, near, far, starts, counts, V, Lc)
    return out


def run(kernels, target, settings, sched, path, params, state, rng, s0, n, rec) -> None:
    """Sweeps s0 .. s0 + n - 1 of one phase, in place."""
    D = path.shape[1]
    fac = factors(state, D, int(settings.blocks_rows), int(settings.blocks_offsets), float(settings.hmc_factor_drop))
    kernels.blocks_run(path, params, state, target, sched, hmc.leapfrog(settings), rng, s0, n, rec, fac)


def block_target(target, r0, r1):
    """``target`` of the rows [r0, r1) alone (its observations and known inputs there):
    A0 of that sub-window is the terms of A0 those rows touch."""
    t = target
    return Target(t.y[r0:r1], t.mask[r0:r1], t.observed, t.reads, t.touch, t.ntouch, t.lo, t.hi, t.Rm, t.Rf, t.wf,
                  t.u[r0:r1], t.hdt, t.kind, t.order)  # fmt: skip


def param_move(path, params, target, fac, step, rng, work):
    """One HMC transition of the parameters p along the path's regression on them: in the
    coordinates (u, p) with u = path - V p (V = ``fac.V``, :class:`Factors`; a linear map
    of unit Jacobian), p moves given u, so a step dp moves the path by V dp with it. Mass
    matrix Lc Lc^T = S (``fac.Lc``), :data:`PARAM_LEAPFROG` steps of ``step``; in place.
    Returns (accepted, diverging, alpha)."""
    Fc, g, dx, dp, gpath, gparams, saved, p, v, pp, pv, psave, whole, gd = work
    m1, D = path.shape
    K = params.shape[0]
    V, Lc = fac.V, fac.Lc
    order = target.order
    lo, hi = target.lo, target.hi
    n_leap = PARAM_LEAPFROG
    eps = step
    a0 = gradient_into(path, params, target, Fc, g, dx, dp, gpath, gparams)
    along(V, gpath, gparams, order, gd)
    k0 = 0.0
    for k in range(K):
        pp[k] = rng.standard_normal()
        k0 += pp[k] * pp[k]
        psave[k] = params[k]
    for n in range(m1):
        for c in range(D):
            whole[n, c] = path[n, c]
    lower_solve(Lc, gd, pv)
    for k in range(K):
        pp[k] -= 0.5 * eps * pv[k]
    a1 = a0
    inside = True
    for i in range(n_leap):
        upper_solve(Lc, pp, pv)
        for k in range(K):
            params[k] += eps * pv[k]
            if not lo[k] <= params[k] <= hi[k]:
                inside = False
        if not inside:
            break
        for n in range(m1):
            for c in range(D):
                row = V[n * D + order[c]]
                s = 0.0
                for k in range(K):
                    s += row[k] * pv[k]
                path[n, c] += eps * s
        a1 = gradient_into(path, params, target, Fc, g, dx, dp, gpath, gparams)
        along(V, gpath, gparams, order, gd)
        lower_solve(Lc, gd, pv)
        h = eps if i < n_leap - 1 else 0.5 * eps
        for k in range(K):
            pp[k] -= h * pv[k]
    k1 = 0.0
    for k in range(K):
        k1 += pp[k] * pp[k]
    dH = (a1 + 0.5 * k1) - (a0 + 0.5 * k0)
    accepted = False
    if inside:
        u = rng.random()
        accepted = dH <= 0.0 or u < np.exp(-dH)
    if not accepted:
        for k in range(K):
            params[k] = psave[k]
        for n in range(m1):
            for c in range(D):
                path[n, c] = whole[n, c]
    alpha = 0.0 if not inside or not np.isfinite(dH) else (1.0 if dH <= 0.0 else np.exp(-dH))
    return accepted, inside and not (-np.inf < dH <= MAX_DELTA_H), alpha


def along(V, gpath, gparams, order, out):
    """out <- dA0/dp + V^T dA0/dpath: A0's gradient along the parameters' move (u fixed)."""
    m1, D = gpath.shape
    K = out.shape[0]
    for k in range(K):
        out[k] = gparams[k]
    for n in range(m1):
        for c in range(D):
            row = V[n * D + order[c]]
            x = gpath[n, c]
            for k in range(K):
                out[k] += row[k] * x


def lower_solve(Lc, b, x):
    """x <- Lc^{-1} b (Lc lower triangular, K x K)."""
    K = b.shape[0]
    for k in range(K):
        s = b[k]
        for j in range(k):
            s -= Lc[k, j] * x[j]
        x[k] = s / Lc[k, k]


def upper_solve(Lc, b, x):
    """x <- Lc^{-T} b."""
    K = b.shape[0]
    for k in range(K - 1, -1, -1):
        s = b[k]
        for j in range(k + 1, K):
            s -= Lc[j, k] * x[j]
        x[k] = s / Lc[k, k]


def block_move(path, params, target, fac, j, a, b, eps, n_leap, rng, work):
    """One HMC transition of the rows [a, b) given x(a - 1), x(b) and the parameters
    (mass matrix: the block's part of partition j's factor in ``fac``, :class:`Factors`);
    in place. Its potential is A0 of the sub-window
    [a - 1, b + 1) (clipped to the window): the terms the block touches, and the
    neighbours' measurement terms, which it does not change. Returns (accepted, diverging,
    alpha)."""
    Fc, g, dx, dp, gpath, gparams, saved, p, v, pp, pv, psave, whole, gd = work
    m1, D = path.shape
    N = m1 * D
    order = target.order
    r0, r1 = max(a - 1, 0), min(b + 1, m1)
    sub = path[r0:r1]
    st = block_target(target, r0, r1)
    r = r1 - r0
    Fs, gs, gps = Fc[:r], g[: r - 1], gpath[:r]
    lo, hi = a * D, b * D
    nv = hi - lo
    lower = Layout(fac.cols[j, lo:hi], fac.near, fac.far)
    upper = Layout(fac.rowb[j, N - hi : N - lo], fac.near, fac.far)
    pb, vb = p[:nv], v[:nv]
    a0 = gradient_into(sub, params, st, Fs, gs, dx, dp, gps, gparams)
    k0 = 0.0
    for j in range(nv):
        pb[j] = rng.standard_normal()
        k0 += pb[j] * pb[j]
    for n in range(a, b):
        for c in range(D):
            saved[n - a, c] = path[n, c]
            vb[(n - a) * D + order[c]] = gps[n - r0, c]
    band_solve_lower(lower, vb)
    for j in range(nv):
        pb[j] -= 0.5 * eps * vb[j]
    a1 = a0
    for step in range(n_leap):
        for j in range(nv):
            vb[j] = pb[j]
        band_solve_upper(upper, vb)
        for n in range(a, b):
            for c in range(D):
                path[n, c] += eps * vb[(n - a) * D + order[c]]
        a1 = gradient_into(sub, params, st, Fs, gs, dx, dp, gps, gparams)
        for n in range(a, b):
            for c in range(D):
                vb[(n - a) * D + order[c]] = gps[n - r0, c]
        band_solve_lower(lower, vb)
        h = eps if step < n_leap - 1 else 0.5 * eps
        for j in range(nv):
            pb[j] -= h * vb[j]
    k1 = 0.0
    for j in range(nv):
        k1 += pb[j] * pb[j]
    dH = (a1 + 0.5 * k1) - (a0 + 0.5 * k0)
    u = rng.random()
    accepted = dH <= 0.0 or u < np.exp(-dH)  # a NaN dH is rejected
    if not accepted:
        for n in range(a, b):
            for c in range(D):
                path[n, c] = saved[n - a, c]
    alpha = 0.0 if not np.isfinite(dH) else (1.0 if dH <= 0.0 else np.exp(-dH))
    return accepted, not (-np.inf < dH <= MAX_DELTA_H), alpha


def blocks_run(path, params, state, target, sched, leap, rng, s0, n_iter, rec, fac):
    """Sweeps s0 .. s0 + n_iter - 1 (the module doc), recorded, in place."""
    m1, D = path.shape
    K = params.shape[0]
    R = target.reads.shape[1]
    starts, counts = fac.starts, fac.counts
    rows = 0
    for j in range(starts.shape[0]):
        for i in range(counts[j]):
            rows = max(rows, starts[j, i + 1] - starts[j, i])
    work = (np.empty((m1, D)), np.empty((m1 - 1, D)), np.empty(R), np.empty(K), np.empty((m1, D)), np.empty(K),
            np.empty((rows, D)), np.empty(rows * D), np.empty(rows * D), np.empty(K), np.empty(K), np.empty(K),
            np.empty((m1, D)), np.empty(K))  # fmt: skip
    offsets = starts.shape[0]
    for s in range(s0, s0 + n_iter):
        diverging = False
        p_accepted = True
        if K > 0:
            p_accepted, p_div, p_alpha = param_move(path, params, target, fac, state.pstep[0], rng, work)
            diverging = p_div
            if sched.adapt and sched.dual_averaging:
                dual_average(state.pstep, state.pdual, sched.target_accept, p_alpha, np.inf)
        j = min(int(rng.random() * offsets), offsets - 1)
        n_leap = leapfrog_steps(leap.n, leap.time, state.step[0])
        eps = state.step[0] * (1.0 + leap.jitter * (2.0 * rng.random() - 1.0))
        n_acc, alpha_sum = 0, 0.0
        for i in range(counts[j]):
            accepted, d, alpha = block_move(path, params, target, fac, j, starts[j, i], starts[j, i + 1], eps, n_leap,
                                            rng, work)  # fmt: skip
            n_acc += 1 if accepted else 0
            alpha_sum += alpha
            diverging = diverging or d
        if sched.adapt and sched.dual_averaging:
            dual_average(state.step, state.dual, sched.target_accept, alpha_sum / counts[j], np.inf)
        # acceptance classes: the blocks count for the path's (observed, unobserved), the parameters' move for theirs
        w = rec.acc_window
        for c in range(2):
            w[2 * c] += n_acc
            w[2 * c + 1] += counts[j]
        if K > 0:
            w[4] += 1 if p_accepted else 0
            w[5] += 1
        record_energy(rec, s, np.nan, diverging)
        record_step(rec, s, 1.0, path, params, target, work[0], work[1], False)
