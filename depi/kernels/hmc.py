"""Template kernel: Hamiltonian Monte Carlo on the whole path and parameters at once,
preconditioned by the Gauss-Newton Hessian of A0 (see :mod:`depi._jit`).

With z = (path in time-major order, parameters) and a fixed factor H = L L^T of the
Gauss-Newton Hessian

    H = Rf J^T J + diag(measurement curvature),   J = dg/dz,

taken at one point during burn-in (:func:`gauss_newton`, :mod:`depi.kernels.banded`),
one transition is standard HMC with mass matrix H: momentum p ~ N(0, I) in the
whitened coordinates u = L^T z, ``n_leap`` leapfrog steps

    p -= (eps/2) L^{-1} dA0/dz;   z += eps L^{-T} p;   p -= (eps/2) L^{-1} dA0/dz,

and a Metropolis test on the energy A0(z) + |p|^2 / 2. In the right basin the posterior
is close to Gaussian with Hessian H, so in u it is close to N(0, I) and a few leapfrog
steps move every path value and parameter far (the single-site kernel's correlations
along the path are gone). The step eps is drawn uniformly in eps0 (1 +- jitter) each
transition (avoids periodic trajectories). A proposal leaving a parameter's bounds has
zero prior density and is rejected. H, eps0 and n_leap are fixed after burn-in, so the
recorded transitions leave exp(-A0) exactly invariant.

Transitions are numbered globally like sweeps: transitions before ``burnin`` adapt eps0
every ``adapt_every`` towards ``target_accept`` (log-step gain ``adapt_gain``), later
ones are recorded (moments, thinned samples, end states) exactly as in
:mod:`depi.kernels.metropolis`, so a run split into calls gives identical results.
"""

import numpy as np

from depi.kernels.action import fill_cache, gradient_into, measurement_total, model_total
from depi.kernels.banded import solve_lower, solve_upper
from depi.kernels.common import GAUSSIAN
from depi.moments import accumulate


def gauss_newton(path, params, y, mask, reads, Rm, Rf, hdt, kind, ridge, band, border, C):
    """The Gauss-Newton Hessian of A0 at (path, params) in bordered band storage
    (:mod:`depi.kernels.banded`): ``band : (N, 2D)``, ``border : (N + K, K)`` (B in the
    first N rows), ``C : (K, K)``. ``ridge`` is added to the diagonal."""
    m1, D = path.shape
    R = reads.shape[1]
    K = params.shape[0]
    N = m1 * D
    w = band.shape[1] - 1
    band[:, :] = 0.0
    border[:, :] = 0.0
    C[:, :] = 0.0
    dx0 = np.empty(R)
    dx1 = np.empty(R)
    dp0 = np.empty(K)
    dp1 = np.empty(K)
    cols = np.empty(2 * (R + 1), np.int64)
    vals = np.empty(2 * (R + 1))
    vp = np.empty(K)
    for n in range(m1 - 1):
        for b in range(D):
            # Row (n, b) of J: dg_b(n)/dz, a few path entries and every parameter.
            component_grad(path[n], params, b, reads, dx0, dp0)  # noqa: F821  (bound per model)
            component_grad(path[n + 1], params, b, reads, dx1, dp1)  # noqa: F821
            nnz = 0
            for t in range(2):
                for r in range(R + 1):
                    if r < R:
                        c = reads[b, r]
                        v = -hdt * (dx0[r] if t == 0 else dx1[r])
                    else:
                        c = b
                        v = -1.0 if t == 0 else 1.0
                    col = (n + t) * D + c
                    found = False
                    for j in range(nnz):
                        if cols[j] == col:
                            vals[j] += v
                            found = True
                            break
                    if not found:
                        cols[nnz] = col
                        vals[nnz] = v
                        nnz += 1
            for k in range(K):
                vp[k] = -hdt * (dp0[k] + dp1[k])
            for i in range(nnz):
                for j in range(nnz):
                    d = cols[i] - cols[j]
                    if 0 <= d <= w:
                        band[cols[i], d] += Rf * vals[i] * vals[j]
                for k in range(K):
                    border[cols[i], k] += Rf * vals[i] * vp[k]
            for k in range(K):
                for l in range(K):
                    C[k, l] += Rf * vp[k] * vp[l]
    for n in range(m1):
        for a in range(D):
            if mask[n, a]:
                if kind == GAUSSIAN:
                    band[n * D + a, 0] += Rm
                else:  # Lorentzian: the Gauss-Newton part of its curvature
                    r = path[n, a] - y[n, a]
                    band[n * D + a, 0] += 4.0 * Rm / (1.0 + 0.5 * Rm * r * r)
    for i in range(N):
        band[i, 0] += ridge
    for k in range(K):
        C[k, k] += ridge


def energy_gradient(z, path, params, y, mask, reads, Rm, Rf, hdt, kind, Fc, g, dx, dp, gpath, gparams, gz):
    """A0 and its gradient ``gz`` at the flat point z (copied into ``path``, ``params``)."""
    m1, D = path.shape
    K = params.shape[0]
    N = m1 * D
    for n in range(m1):
        for a in range(D):
            path[n, a] = z[n * D + a]
    for k in range(K):
        params[k] = z[N + k]
    a0 = gradient_into(path, params, y, mask, reads, Rm, Rf, hdt, kind, Fc, g, dx, dp, gpath, gparams)
    for n in range(m1):
        for a in range(D):
            gz[n * D + a] = gpath[n, a]
    for k in range(K):
        gz[N + k] = gparams[k]
    return a0


def run_hmc(
    path, params, step, acc_adapt, band, border,
    y, mask, reads, lo, hi, Rm, Rf, hdt, kind,
    n_leap, jitter, burnin, adapt_every, adapt_gain, target_accept,
    thin, end_stride, trace_stride,
    rng, s0, n_iter,
    mom_count, mom_mean, mom_m2, mom_m3, mom_m4,
    samples_path, samples_params, sample_sweep,
    end_x, end_params, end_sweep,
    trace_sweep, trace_beta, trace_meas, trace_model, trace_accept, trace_params,
    snapshot_stride, snap_sweep, snap_path, snap_params,
    acc_window, cursor,
):  # fmt: skip
    """Transitions s0 .. s0 + n_iter - 1; ``path``, ``params``, ``step[0]`` (eps0) and
    ``acc_adapt[0]`` (accepted since the last adaptation) are updated in place."""
    m1, D = path.shape
    m = m1 - 1
    K = params.shape[0]
    N = m1 * D
    S = N + K
    Fc = np.empty((m1, D))
    g = np.empty((m1 - 1, D))
    dx = np.empty(reads.shape[1])
    dp = np.empty(K)
    gpath = np.empty((m1, D))
    gparams = np.empty(K)
    work_path = np.empty((m1, D))
    work_params = np.empty(K)
    z = np.empty(S)
    zc = np.empty(S)
    gz = np.empty(S)
    gc = np.empty(S)
    p = np.empty(S)
    v = np.empty(S)
    for n in range(m1):
        for a in range(D):
            zc[n * D + a] = path[n, a]
    for k in range(K):
        zc[N + k] = params[k]
    a_cur = energy_gradient(zc, work_path, work_params, y, mask, reads, Rm, Rf, hdt, kind,
                            Fc, g, dx, dp, gpath, gparams, gc)  # fmt: skip

    for s in range(s0, s0 + n_iter):
        eps = step[0] * (1.0 + jitter * (2.0 * rng.random() - 1.0))
        kinetic0 = 0.0
        for i in range(S):
            p[i] = rng.standard_normal()
            kinetic0 += p[i] * p[i]
        for i in range(S):
            z[i] = zc[i]
            v[i] = gc[i]
        solve_lower(band, border, v)
        for i in range(S):
            p[i] -= 0.5 * eps * v[i]
        a_new = a_cur
        inside = True
        for step_i in range(n_leap):
            for i in range(S):
                v[i] = p[i]
            solve_upper(band, border, v)
            for i in range(S):
                z[i] += eps * v[i]
            for k in range(K):
                if z[N + k] < lo[k] or z[N + k] > hi[k]:
                    inside = False
            if not inside:
                break
            a_new = energy_gradient(z, work_path, work_params, y, mask, reads, Rm, Rf, hdt, kind,
                                    Fc, g, dx, dp, gpath, gparams, gz)  # fmt: skip
            for i in range(S):
                v[i] = gz[i]
            solve_lower(band, border, v)
            h = eps if step_i < n_leap - 1 else 0.5 * eps
            for i in range(S):
                p[i] -= h * v[i]
        accepted = False
        if inside:
            kinetic1 = 0.0
            for i in range(S):
                kinetic1 += p[i] * p[i]
            dH = (a_new + 0.5 * kinetic1) - (a_cur + 0.5 * kinetic0)
            u = rng.random()
            if dH <= 0.0 or u < np.exp(-dH):  # a NaN dH fails both tests: rejected
                accepted = True
        if accepted:
            a_cur = a_new
            for i in range(S):
                zc[i] = z[i]
                gc[i] = gz[i]
        for c in range(3):
            acc_window[2 * c] += 1 if accepted else 0
            acc_window[2 * c + 1] += 1

        for n in range(m1):
            for a in range(D):
                path[n, a] = zc[n * D + a]
        for k in range(K):
            params[k] = zc[N + k]

        if s < burnin:
            acc_adapt[0] += 1 if accepted else 0
            if (s + 1) % adapt_every == 0:
                rate = acc_adapt[0] / adapt_every
                step[0] *= np.exp(adapt_gain * (rate - target_accept))
                acc_adapt[0] = 0
        else:
            r = s - burnin
            accumulate(zc, mom_count, mom_mean, mom_m2, mom_m3, mom_m4)
            if r % thin == 0:
                i = cursor[0]
                if i >= samples_path.shape[0]:
                    raise ValueError("run_hmc: sample buffer too small")
                samples_path[i, :, :] = path
                samples_params[i, :] = params
                sample_sweep[i] = s
                cursor[0] = i + 1
            if r % end_stride == 0:
                i = cursor[1]
                if i >= end_x.shape[0]:
                    raise ValueError("run_hmc: end-state buffer too small")
                end_x[i, :] = path[m]
                end_params[i, :] = params
                end_sweep[i] = s
                cursor[1] = i + 1

        if (s + 1) % trace_stride == 0:
            i = cursor[2]
            if i >= trace_sweep.shape[0]:
                raise ValueError("run_hmc: trace buffer too small")
            fill_cache(path, params, reads, hdt, Fc, g)
            trace_sweep[i] = s
            trace_beta[i] = 1.0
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
                raise ValueError("run_hmc: snapshot buffer too small")
            snap_sweep[i] = s
            snap_path[i, :, :] = path
            snap_params[i, :] = params
            cursor[3] = i + 1
