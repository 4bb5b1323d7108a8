"""Template kernels: the model's full vector field and 4th-order Runge-Kutta (see
:mod:`depi._jit`). Used for twin-data truth and for forecasts beyond t_m."""

import numpy as np


def vector_field(x, p, reads, out):
    """``out[b] = F_b(x, p)`` for every b."""
    for b in range(x.shape[0]):
        out[b] = component(x, p, b, reads)  # noqa: F821  (bound per model)


def rk4_trajectory(x0, p, reads, dt, steps, out):
    """Integrate from ``x0 : (D,)`` for ``steps`` steps of ``dt`` into ``out : (steps+1, D)``."""
    D = x0.shape[0]
    k1 = np.empty(D)
    k2 = np.empty(D)
    k3 = np.empty(D)
    k4 = np.empty(D)
    tmp = np.empty(D)
    out[0, :] = x0
    for i in range(steps):
        x = out[i]
        vector_field(x, p, reads, k1)
        for b in range(D):
            tmp[b] = x[b] + 0.5 * dt * k1[b]
        vector_field(tmp, p, reads, k2)
        for b in range(D):
            tmp[b] = x[b] + 0.5 * dt * k2[b]
        vector_field(tmp, p, reads, k3)
        for b in range(D):
            tmp[b] = x[b] + dt * k3[b]
        vector_field(tmp, p, reads, k4)
        for b in range(D):
            out[i + 1, b] = x[b] + dt / 6.0 * (k1[b] + 2.0 * k2[b] + 2.0 * k3[b] + k4[b])


def rk4_ensemble(x0s, ps, reads, dt, steps, out):
    """Integrate each member: ``x0s : (E, D)``, ``ps : (E, K)``, ``out : (E, steps+1, D)``."""
    for e in range(x0s.shape[0]):
        rk4_trajectory(x0s[e], ps[e], reads, dt, steps, out[e])
