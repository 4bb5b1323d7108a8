"""Kernel: single-site Metropolis sweeps with annealing (templates: see :mod:`depi._jit`).

One sweep visits every path value x_a(n) in order (n outer, a inner), then every
parameter. A move x_a(n) -> x_a(n) + s_a(n) z, z ~ N(0, 1), changes the action by

  dA = [meas(y_a(n), x') - meas(y_a(n), x)]                    (if (n, a) is observed)
     + (beta Rf / 2) sum_{b in touch(a)} [g_b(n-1)'^2 - g_b(n-1)^2 + g_b(n)'^2 - g_b(n)^2]

computed from the cached F(x(n)) and g(n) and the new local terms only: touch(a) is
{a} and the components whose F_b reads x_a. A parameter move recomputes F and g
everywhere (it touches every term). Moves leaving a parameter's bounds are rejected
(uniform prior). Accepted with probability min(1, exp(-dA)).

Sweeps are numbered globally from 0; the phase's :class:`~depi.kernels.common.Schedule`
gives beta (annealing) and whether step sizes adapt (each site and parameter towards
``target_accept``, every ``adapt_every`` sweeps). After each sweep the shared recorder
(:func:`depi.kernels.record.record_step`) records it. All decisions depend on the global
sweep index only, so splitting a run into calls changes nothing.

Kernel state (:class:`State`): each site's and parameter's proposal step and its
acceptance count since the last adaptation. ``acc_window`` (in the recorder) counts
(accepted, attempted) for observed components, unobserved components and parameters.
"""

from typing import NamedTuple

import numpy as np

from depi._jit import inline
from depi.kernels.action import fill_cache
from depi.kernels.common import Schedule, beta_at, gterm, measurement_site
from depi.kernels.record import record_step

NAME = "metropolis"
TEMPLATES = ("site_commit", "param_delta", "metropolis_run")
#: Needs a Gauss-Newton mass matrix built at its phase's start (:mod:`depi.burnin`).
PRECONDITIONED = False
#: Runtime estimate for cluster jobs (workflow/rules/common.smk): ns per path value and
#: sweep, from an idle ``benchmarks/bench_sampler.py`` (commit ee26f79).
NS_PER_SITE_STEP = 55.0


class State(NamedTuple):
    """The Metropolis kernel's own part of the chain state."""

    step_path: np.ndarray  # (m+1, D) proposal standard deviations
    step_params: np.ndarray  # (K,)
    accepted_path: np.ndarray  # (m+1, D) int64, accepted since the last adaptation
    accepted_params: np.ndarray  # (K,) int64


#: Dimension names of the state's arrays in a checkpoint (:mod:`depi.storage`).
DIMS = {"step_path": ("time", "component"), "step_params": ("parameter",),
        "accepted_path": ("time", "component"), "accepted_params": ("parameter",)}  # fmt: skip


def init(problem, settings) -> State:
    """Every step ``initial_step`` (a parameter's at most its bounds' width), no counts."""
    shape, K = (problem.m + 1, problem.D), problem.K
    s = float(settings.initial_step)
    return State(np.full(shape, s), np.minimum(np.full(K, s), problem.hi - problem.lo),
                 np.zeros(shape, np.int64), np.zeros(K, np.int64))  # fmt: skip


def tuning(settings, state: State) -> dict:
    """What the diagnostics check of this kernel: the acceptance target only (each site's
    step follows its own posterior width, so a small one is no collapse; no Hamiltonian)."""
    return {"initial_step": float(settings.initial_step), "target_accept": float(settings.target_accept),
            "step": None, "energy": None}  # fmt: skip


def describe(settings) -> str:
    """This kernel and its settings in a sentence (the report's front page, :mod:`depi.frontpage`)."""
    return (f"single-site Metropolis sweeps (the paper's): every path value x_a(n) and every parameter in turn, a "
            f"Gaussian proposal of its own step size (initial {settings.initial_step:g}, adapted every "
            f"{settings.adapt_every} sweeps during burn-in towards acceptance {settings.target_accept:g} with gain "
            f"{settings.adapt_gain:g}, frozen while recording)")  # fmt: skip


def transition_seconds(settings, sites: int, D: int) -> float:
    """Runtime estimate of one sweep over ``sites`` path values (linear in them, whatever D)."""
    return sites * NS_PER_SITE_STEP * 1e-9


def schedule(settings, phase) -> Schedule:
    """The phase's schedule with this kernel's adaptation settings."""
    return Schedule(phase.start, float(phase.beta0), phase.anneal, phase.adapt, settings.adapt_every,
                    float(settings.adapt_gain), float(settings.target_accept), False)  # fmt: skip


def run(kernels, target, settings, sched, path, params, state, rng, s0, n, rec) -> None:
    """Sweeps s0 .. s0 + n - 1 of one phase, in place (the model's compiled kernel)."""
    kernels.metropolis_run(path, params, state, target, sched, rng, s0, n, rec)


@inline
def site_commit(path, Fc, g, touch, ntouch, n, a, x_new, Fnew, gprev, gnext):
    """Accept a site move: store x_new and the new F_b(x(n)), g_b(n-1), g_b(n) of the
    touched components, computed while evaluating the move."""
    m = path.shape[0] - 1
    path[n, a] = x_new
    for j in range(ntouch[a]):
        b = touch[a, j]
        Fc[n, b] = Fnew[j]
        if n > 0:
            g[n - 1, b] = gprev[j]
        if n < m:
            g[n, b] = gnext[j]


@inline
def param_delta(path, params, g, target, half_bRf, k, p_new, Fs, gs):
    """Action change of moving parameter k to ``p_new`` (every model term changes).

    Writes the new F and g into ``Fs``, ``gs``; leaves ``params`` unchanged.
    """
    reads, u, wf, hdt = target.reads, target.u, target.wf, target.hdt
    m1, D = path.shape
    p_old = params[k]
    params[k] = p_new
    for n in range(m1):
        xn = path[n]
        un = u[n]
        for b in range(D):
            Fs[n, b] = component(xn, params, un, b, reads)  # noqa: F821  (bound per model)
    params[k] = p_old
    dsq = 0.0
    for n in range(m1 - 1):
        for b in range(D):
            v = gterm(path[n + 1, b], path[n, b], Fs[n + 1, b], Fs[n, b], hdt)
            gs[n, b] = v
            dsq += wf[b] * (v * v - g[n, b] * g[n, b])
    return half_bRf * dsq


def metropolis_run(path, params, state, target, sched, rng, s0, n_sweeps, rec):
    """Sweeps s0 .. s0 + n_sweeps - 1: ``path``, ``params``, ``state`` and ``rec`` in place."""
    y, mask, observed, reads, touch, ntouch, lo, hi, Rm, Rf, wf, u, hdt, kind, _ = target
    step_path, step_params, acc_path, acc_params = state
    acc_window = rec.acc_window
    m1, D = path.shape
    m = m1 - 1
    K = params.shape[0]
    W = touch.shape[1]
    Fc = np.empty((m1, D))
    g = np.empty((m1 - 1, D))
    Fs = np.empty((m1, D))
    gs = np.empty((m1 - 1, D))
    fill_cache(path, params, u, reads, hdt, Fc, g)
    Fnew = np.empty(W)
    gprev = np.empty(W)
    gnext = np.empty(W)
    unit = True  # one model weight for all components (wf = 1): the hot loop skips the multiply
    for b in range(D):
        if wf[b] != 1.0:
            unit = False
    adapt_every = sched.adapt_every
    adapt_gain = sched.adapt_gain
    target_accept = sched.target_accept

    for s in range(s0, s0 + n_sweeps):
        beta = beta_at(s - sched.start, sched.beta0, sched.anneal)
        half_bRf = 0.5 * beta * Rf

        for n in range(m1):
            un = u[n]
            for a in range(D):
                x_new = path[n, a] + step_path[n, a] * rng.standard_normal()
                x_old = path[n, a]
                dA = 0.0
                if mask[n, a]:
                    dA = measurement_site(y[n, a], x_new, Rm[a], kind) - measurement_site(y[n, a], x_old, Rm[a], kind)
                path[n, a] = x_new
                xn = path[n]
                dsq = 0.0
                for j in range(ntouch[a]):
                    b = touch[a, j]
                    Fb = component(xn, params, un, b, reads)  # noqa: F821  (bound per model)
                    Fnew[j] = Fb
                    if n > 0:
                        v = gterm(path[n, b], path[n - 1, b], Fb, Fc[n - 1, b], hdt)
                        gprev[j] = v
                        if unit:
                            dsq += v * v - g[n - 1, b] * g[n - 1, b]
                        else:
                            dsq += wf[b] * (v * v - g[n - 1, b] * g[n - 1, b])
                    if n < m:
                        v = gterm(path[n + 1, b], path[n, b], Fc[n + 1, b], Fb, hdt)
                        gnext[j] = v
                        if unit:
                            dsq += v * v - g[n, b] * g[n, b]
                        else:
                            dsq += wf[b] * (v * v - g[n, b] * g[n, b])
                # The hot loop is written out here: as a called function (even inlined at
                # Numba-IR level) this block ran at a quarter of the speed.
                path[n, a] = x_old
                dA += half_bRf * dsq
                cls = 0 if observed[a] else 2
                acc_window[cls + 1] += 1
                if dA <= 0.0 or rng.random() < np.exp(-dA):
                    site_commit(path, Fc, g, touch, ntouch, n, a, x_new, Fnew, gprev, gnext)
                    acc_path[n, a] += 1
                    acc_window[cls] += 1

        for k in range(K):
            acc_window[5] += 1
            p_old = params[k]
            p_new = p_old + step_params[k] * rng.standard_normal()
            if p_new < lo[k] or p_new > hi[k]:
                continue
            dA = param_delta(path, params, g, target, half_bRf, k, p_new, Fs, gs)
            if dA <= 0.0 or rng.random() < np.exp(-dA):
                params[k] = p_new
                Fc[:, :] = Fs
                g[:, :] = gs
                acc_params[k] += 1
                acc_window[4] += 1

        if sched.adapt and (s + 1) % adapt_every == 0:
            for n in range(m1):
                for a in range(D):
                    rate = acc_path[n, a] / adapt_every
                    step_path[n, a] *= np.exp(adapt_gain * (rate - target_accept))
                    acc_path[n, a] = 0
            for k in range(K):
                rate = acc_params[k] / adapt_every
                step_params[k] *= np.exp(adapt_gain * (rate - target_accept))
                step_params[k] = min(step_params[k], hi[k] - lo[k])
                acc_params[k] = 0

        record_step(rec, s, beta, path, params, target, Fc, g, True)
