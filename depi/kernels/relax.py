"""Template kernel: relaxation of the action by its gradient flow (see :mod:`depi._jit`).

dX/ds = -dA0/dX (the paper's noiseless Langevin equation; A0 decreases along it, since
dA0/ds = -|dX/ds|^2), integrated by the embedded Heun-Euler pair (orders 2 and 1) with
adaptive step control, from a start X(0) until |dA0/dX| < ``gtol`` (2-norm over path
and parameters) or ``max_evals`` gradient evaluations. Parameters are projected into
their bounds (the uniform prior's support).

``info`` receives: [A0 at the end, gradient norm, accepted steps, gradient evaluations,
s reached].
"""

import numpy as np


def project_gradient(params, lo, hi, gk):
    """Zero the gradient of a parameter held at a bound that the flow pushes against."""
    for k in range(params.shape[0]):
        if (params[k] <= lo[k] and gk[k] > 0.0) or (params[k] >= hi[k] and gk[k] < 0.0):
            gk[k] = 0.0


def gradient_flow(path, params, y, mask, reads, Rm, Rf, hdt, kind, lo, hi, gtol, rtol, h, max_evals, info):
    m1, D = path.shape
    K = params.shape[0]
    g1p = np.empty((m1, D))
    g1k = np.empty(K)
    g2p = np.empty((m1, D))
    g2k = np.empty(K)
    tp = np.empty((m1, D))
    tk = np.empty(K)
    a0 = action_gradient(path, params, y, mask, reads, Rm, Rf, hdt, kind, g1p, g1k)  # noqa: F821
    project_gradient(params, lo, hi, g1k)
    evals = 1
    steps = 0
    s = 0.0
    gnorm = np.sqrt(np.sum(g1p * g1p) + np.sum(g1k * g1k))
    while gnorm >= gtol and evals < max_evals:
        # Euler predictor, then Heun corrector; their difference estimates the error.
        for n in range(m1):
            for a in range(D):
                tp[n, a] = path[n, a] - h * g1p[n, a]
        for k in range(K):
            tk[k] = min(max(params[k] - h * g1k[k], lo[k]), hi[k])
        action_gradient(tp, tk, y, mask, reads, Rm, Rf, hdt, kind, g2p, g2k)  # noqa: F821
        evals += 1
        err = 0.0
        scale = 0.0
        for n in range(m1):
            for a in range(D):
                d = 0.5 * h * (g2p[n, a] - g1p[n, a])
                err += d * d
                scale += path[n, a] * path[n, a]
        for k in range(K):
            d = 0.5 * h * (g2k[k] - g1k[k])
            err += d * d
            scale += params[k] * params[k]
        err = np.sqrt(err)
        tol = rtol * (1.0 + np.sqrt(scale))
        if err <= tol:
            for n in range(m1):
                for a in range(D):
                    path[n, a] -= 0.5 * h * (g1p[n, a] + g2p[n, a])
            for k in range(K):
                params[k] = min(max(params[k] - 0.5 * h * (g1k[k] + g2k[k]), lo[k]), hi[k])
            s += h
            steps += 1
            a0 = action_gradient(path, params, y, mask, reads, Rm, Rf, hdt, kind, g1p, g1k)  # noqa: F821
            project_gradient(params, lo, hi, g1k)
            evals += 1
            gnorm = np.sqrt(np.sum(g1p * g1p) + np.sum(g1k * g1k))
        # Standard controller for an order-1 error estimate, with limits on the change.
        factor = 0.9 * np.sqrt(tol / max(err, 1e-300))
        h *= min(4.0, max(0.2, factor))
    info[0] = a0
    info[1] = gnorm
    info[2] = steps
    info[3] = evals
    info[4] = s
