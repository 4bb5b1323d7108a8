"""Template kernels for the action A0 and its exact gradient (see :mod:`depi._jit`).

A0(X, p) = sum over observed (n, l) of the measurement term at weight Rm_l (Gaussian or
           Lorentzian)
         + (beta Rf / 2) sum_{n=0}^{m-1} sum_b wf_b g_b(x(n), x(n+1), p)^2,
g(n) = x(n+1) - x(n) - (dt/2) [F(x(n+1), p, u(n+1)) + F(x(n), p, u(n))],

with known inputs u at the grid times and per-component model weights Rf_b = Rf wf_b
(:class:`depi.kernels.common.Target`). ``component`` and ``component_grad`` are the
model's F_b and dF_b, bound per model. Arrays: ``path : (m+1, D)``, ``params : (K,)``,
``y, mask : (m+1, D)``, ``u : (m+1, U)``, ``reads : (D, R)``, caches ``Fc : (m+1, D)``
and ``g : (m, D)``.
"""

import numpy as np

from depi._jit import inline
from depi.kernels.common import gterm, measurement_site, measurement_site_grad


def fill_cache(path, params, u, reads, hdt, Fc, g):
    """Fill ``Fc[n, b] = F_b(x(n), p, u(n))`` and ``g[n, b]`` from scratch."""
    m1, D = path.shape
    for n in range(m1):
        xn = path[n]
        un = u[n]
        for b in range(D):
            Fc[n, b] = component(xn, params, un, b, reads)  # noqa: F821  (bound per model)
    for n in range(m1 - 1):
        for b in range(D):
            g[n, b] = gterm(path[n + 1, b], path[n, b], Fc[n + 1, b], Fc[n, b], hdt)


def measurement_total(path, y, mask, Rm, kind):
    """The measurement term over observed (n, a) only; ``Rm : (D,)`` per component."""
    m1, D = path.shape
    total = 0.0
    for n in range(m1):
        for a in range(D):
            if mask[n, a]:
                total += measurement_site(y[n, a], path[n, a], Rm[a], kind)
    return total


def model_total(g, Rf, wf):
    """(Rf/2) sum_n sum_b wf_b g_b(n)^2 (``wf : (D,)`` relative per-component weights)."""
    total = 0.0
    for n in range(g.shape[0]):
        for b in range(g.shape[1]):
            total += wf[b] * (g[n, b] * g[n, b])
    return 0.5 * Rf * total


def site_terms(path, params, target, out):
    """Write into ``out : (m+1, D)`` the terms of A0 that belong to each path value x_a(n):
    its measurement term where (n, a) is observed, and the model term (Rf/2) wf_a g_a(n)^2
    of the residual from n to n + 1 (none at n = m); they add up to A0
    (:func:`depi.burnin.splice` compares relaxations by their sums over tiles)."""
    m1, D = path.shape
    Fc = np.empty((m1, D))
    g = np.empty((m1 - 1, D))
    fill_cache(path, params, target.u, target.reads, target.hdt, Fc, g)
    y, mask = target.y, target.mask
    for n in range(m1):
        for a in range(D):
            t = measurement_site(y[n, a], path[n, a], target.Rm[a], target.kind) if mask[n, a] else 0.0
            if n < m1 - 1:
                t += 0.5 * target.Rf * target.wf[a] * (g[n, a] * g[n, a])
            out[n, a] = t


def action_parts(path, params, target):
    """(measurement term, model term (Rf/2) sum |g|^2) of a path."""
    m1, D = path.shape
    Fc = np.empty((m1, D))
    g = np.empty((m1 - 1, D))
    fill_cache(path, params, target.u, target.reads, target.hdt, Fc, g)
    return (measurement_total(path, target.y, target.mask, target.Rm, target.kind),
            model_total(g, target.Rf, target.wf))  # fmt: skip


def action_gradient(path, params, target, gpath, gparams):
    """Write dA0/dpath into ``gpath : (m+1, D)`` and dA0/dp into ``gparams : (K,)``.

    Returns A0. ``target.Rf`` is the effective model weight (beta Rf while annealing).
    """
    m1, D = path.shape
    Fc = np.empty((m1, D))
    g = np.empty((m1 - 1, D))
    dx = np.empty(target.reads.shape[1])
    dp = np.empty(params.shape[0])
    return gradient_into(path, params, target, Fc, g, dx, dp, gpath, gparams)


def measurement_gradient(path, target, gpath):
    """The measurement term's gradient in the path into ``gpath`` (zero where unobserved)."""
    y, mask, Rm, kind = target.y, target.mask, target.Rm, target.kind
    m1, D = path.shape
    gpath[:, :] = 0.0
    for n in range(m1):
        for a in range(D):
            if mask[n, a]:
                gpath[n, a] += measurement_site_grad(y[n, a], path[n, a], Rm[a], kind)


@inline
def model_gradient_row(n, b, g, Rf, wf, hdt, dx, reads, gpath):
    """Add to ``gpath`` what the model term contributes through x(n)'s component b: x(n)
    enters g(n-1) as x(n+1) and g(n) as x(n), and F_b(x(n)) enters both, with ``dx`` =
    dF_b/dx at x(n) over ``reads[b]``. Returns wF, the weight of dF_b at x(n) in the
    gradient (of the parameters too: their share is wF dF_b/dp)."""
    m1 = gpath.shape[0]
    rfb = Rf * wf[b]
    w_prev = rfb * g[n - 1, b] if n > 0 else 0.0
    w_next = rfb * g[n, b] if n < m1 - 1 else 0.0
    gpath[n, b] += w_prev - w_next
    wF = -hdt * (w_prev + w_next)
    for r in range(reads.shape[1]):
        gpath[n, reads[b, r]] += wF * dx[r]
    return wF


def gradient_into(path, params, target, Fc, g, dx, dp, gpath, gparams):
    """:func:`action_gradient` with caller-provided work arrays ``Fc : (m+1, D)``,
    ``g : (m, D)``, ``dx : (R,)``, ``dp : (K,)`` (no allocation: for the HMC kernel).
    On return ``Fc`` and ``g`` hold F and g of the path."""
    y, mask, reads, Rm, Rf, hdt, kind = target.y, target.mask, target.reads, target.Rm, target.Rf, target.hdt, target.kind
    u, wf = target.u, target.wf
    m1, D = path.shape
    K = params.shape[0]
    fill_cache(path, params, u, reads, hdt, Fc, g)
    measurement_gradient(path, target, gpath)  # noqa: F821  (a template)
    gparams[:] = 0.0
    for n in range(m1):
        xn = path[n]
        un = u[n]
        for b in range(D):
            component_grad(xn, params, un, b, reads, dx, dp)  # noqa: F821  (bound per model)
            wF = model_gradient_row(n, b, g, Rf, wf, hdt, dx, reads, gpath)  # noqa: F821  (a template)
            for k in range(K):
                gparams[k] += wF * dp[k]
    return measurement_total(path, y, mask, Rm, kind) + model_total(g, Rf, wf)
