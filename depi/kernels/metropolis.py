"""Template kernel: single-site Metropolis sweeps with annealing (see :mod:`depi._jit`).

One sweep visits every path value x_a(n) in order (n outer, a inner), then every
parameter. A move x_a(n) -> x_a(n) + s_a(n) z, z ~ N(0, 1), changes the action by

  dA = [meas(y_a(n), x') - meas(y_a(n), x)]                    (if (n, a) is observed)
     + (beta Rf / 2) sum_{b in touch(a)} [g_b(n-1)'^2 - g_b(n-1)^2 + g_b(n)'^2 - g_b(n)^2]

computed from the cached F(x(n)) and g(n) and the new local terms only: touch(a) is
{a} and the components whose F_b reads x_a. A parameter move recomputes F and g
everywhere (it touches every term). Moves leaving a parameter's bounds are rejected
(uniform prior). Accepted with probability min(1, exp(-dA)).

Sweeps are numbered globally from 0: beta follows :func:`beta_at` during the first
``anneal_sweeps``, then ``settle_sweeps`` follow at beta = 1; together they are the
burn-in, during which step sizes adapt every ``adapt_every`` sweeps. Every later sweep is
recorded (moments), every ``thin``-th recorded sweep stored as a sample, every
``end_stride``-th its end state x(m) and parameters. All decisions depend on the global
sweep index only, so splitting a run into calls changes nothing.

Every ``snapshot_stride``-th sweep (0: never) the path and parameters are copied out
for recordings (viewing how annealing and sampling move the path).

``acc_window`` counts (accepted, attempted) for observed components, unobserved
components and parameters since the last trace point; ``cursor`` counts the samples,
end states, trace points and snapshots written into the output buffers.
"""

import numpy as np

from depi._jit import inline
from depi.kernels.action import measurement_total, model_total
from depi.kernels.common import beta_at, gterm, measurement_site
from depi.moments import accumulate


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
def param_delta(path, params, g, reads, half_bRf, hdt, k, p_new, Fs, gs):
    """Action change of moving parameter k to ``p_new`` (every model term changes).

    Writes the new F and g into ``Fs``, ``gs``; leaves ``params`` unchanged.
    """
    m1, D = path.shape
    p_old = params[k]
    params[k] = p_new
    for n in range(m1):
        xn = path[n]
        for b in range(D):
            Fs[n, b] = component(xn, params, b, reads)  # noqa: F821  (bound per model)
    params[k] = p_old
    dsq = 0.0
    for n in range(m1 - 1):
        for b in range(D):
            v = gterm(path[n + 1, b], path[n, b], Fs[n + 1, b], Fs[n, b], hdt)
            gs[n, b] = v
            dsq += v * v - g[n, b] * g[n, b]
    return half_bRf * dsq


def run_sweeps(
    path, params, step_path, step_params, acc_path, acc_params,
    Fc, g, Fs, gs,
    y, mask, observed, reads, touch, ntouch, lo, hi,
    Rm, Rf, hdt, kind,
    beta0, anneal_sweeps, settle_sweeps, adapt_every, adapt_gain, target_accept,
    thin, end_stride, trace_stride,
    rng, sweep0, n_sweeps,
    mom_count, mom_mean, mom_m2, mom_m3, mom_m4, zbuf,
    samples_path, samples_params, sample_sweep,
    end_x, end_params, end_sweep,
    trace_sweep, trace_beta, trace_meas, trace_model, trace_accept, trace_params,
    snapshot_stride, snap_sweep, snap_path, snap_params,
    acc_window, cursor,
):  # fmt: skip
    m1, D = path.shape
    m = m1 - 1
    K = params.shape[0]
    W = touch.shape[1]
    Fnew = np.empty(W)
    gprev = np.empty(W)
    gnext = np.empty(W)
    burnin = anneal_sweeps + settle_sweeps
    nsite = m1 * D

    for s in range(sweep0, sweep0 + n_sweeps):
        beta = beta_at(s, beta0, anneal_sweeps)
        half_bRf = 0.5 * beta * Rf

        for n in range(m1):
            for a in range(D):
                x_new = path[n, a] + step_path[n, a] * rng.standard_normal()
                x_old = path[n, a]
                dA = 0.0
                if mask[n, a]:
                    dA = measurement_site(y[n, a], x_new, Rm, kind) - measurement_site(y[n, a], x_old, Rm, kind)
                path[n, a] = x_new
                xn = path[n]
                dsq = 0.0
                for j in range(ntouch[a]):
                    b = touch[a, j]
                    Fb = component(xn, params, b, reads)  # noqa: F821  (bound per model)
                    Fnew[j] = Fb
                    if n > 0:
                        v = gterm(path[n, b], path[n - 1, b], Fb, Fc[n - 1, b], hdt)
                        gprev[j] = v
                        dsq += v * v - g[n - 1, b] * g[n - 1, b]
                    if n < m:
                        v = gterm(path[n + 1, b], path[n, b], Fc[n + 1, b], Fb, hdt)
                        gnext[j] = v
                        dsq += v * v - g[n, b] * g[n, b]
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
            dA = param_delta(path, params, g, reads, half_bRf, hdt, k, p_new, Fs, gs)
            if dA <= 0.0 or rng.random() < np.exp(-dA):
                params[k] = p_new
                Fc[:, :] = Fs
                g[:, :] = gs
                acc_params[k] += 1
                acc_window[4] += 1

        if s < burnin:
            if (s + 1) % adapt_every == 0:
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
        else:
            r = s - burnin
            for n in range(m1):
                for a in range(D):
                    zbuf[n * D + a] = path[n, a]
            for k in range(K):
                zbuf[nsite + k] = params[k]
            accumulate(zbuf, mom_count, mom_mean, mom_m2, mom_m3, mom_m4)
            if r % thin == 0:
                i = cursor[0]
                if i >= samples_path.shape[0]:
                    raise ValueError("run_sweeps: sample buffer too small")
                samples_path[i, :, :] = path
                samples_params[i, :] = params
                sample_sweep[i] = s
                cursor[0] = i + 1
            if r % end_stride == 0:
                i = cursor[1]
                if i >= end_x.shape[0]:
                    raise ValueError("run_sweeps: end-state buffer too small")
                end_x[i, :] = path[m]
                end_params[i, :] = params
                end_sweep[i] = s
                cursor[1] = i + 1

        if (s + 1) % trace_stride == 0:
            i = cursor[2]
            if i >= trace_sweep.shape[0]:
                raise ValueError("run_sweeps: trace buffer too small")
            trace_sweep[i] = s
            trace_beta[i] = beta
            trace_meas[i] = measurement_total(path, y, mask, Rm, kind)
            trace_model[i] = model_total(g, Rf)
            for c in range(3):
                att = acc_window[2 * c + 1]
                trace_accept[i, c] = acc_window[2 * c] / att if att > 0 else np.nan
                acc_window[2 * c] = 0
                acc_window[2 * c + 1] = 0
            trace_params[i, :] = params
            cursor[2] = i + 1

        if snapshot_stride > 0 and (s + 1) % snapshot_stride == 0:
            i = cursor[3]
            if i >= snap_sweep.shape[0]:
                raise ValueError("run_sweeps: snapshot buffer too small")
            snap_sweep[i] = s
            snap_path[i, :, :] = path
            snap_params[i, :] = params
            cursor[3] = i + 1
