"""Template kernels: the model's full vector field and 4th-order Runge-Kutta (see
:mod:`depi._jit`). Used for twin-data truth and for forecasts beyond t_m.

Known inputs ``u : (steps+1, U)`` are given at the grid times; the half steps use their
linear interpolation (u(n) + u(n+1)) / 2.
"""

import numpy as np


def vector_field(x, p, u, reads, out):
    """``out[b] = F_b(x, p, u)`` for every b."""
    for b in range(x.shape[0]):
        out[b] = component(x, p, u, b, reads)  # noqa: F821  (bound per model)


def rk4_trajectory(x0, p, u, reads, dt, steps, out):
    """Integrate from ``x0 : (D,)`` for ``steps`` steps of ``dt`` into ``out : (steps+1, D)``,
    with inputs ``u : (steps+1, U)`` at the grid times."""
    D = x0.shape[0]
    k1 = np.empty(D)
    k2 = np.empty(D)
    k3 = np.empty(D)
    k4 = np.empty(D)
    tmp = np.empty(D)
    uh = np.empty(u.shape[1])
    out[0, :] = x0
    for i in range(steps):
        x = out[i]
        for j in range(uh.shape[0]):
            uh[j] = 0.5 * (u[i, j] + u[i + 1, j])
        vector_field(x, p, u[i], reads, k1)
        for b in range(D):
            tmp[b] = x[b] + 0.5 * dt * k1[b]
        vector_field(tmp, p, uh, reads, k2)
        for b in range(D):
            tmp[b] = x[b] + 0.5 * dt * k2[b]
        vector_field(tmp, p, uh, reads, k3)
        for b in range(D):
            tmp[b] = x[b] + dt * k3[b]
        vector_field(tmp, p, u[i + 1], reads, k4)
        for b in range(D):
            out[i + 1, b] = x[b] + dt / 6.0 * (k1[b] + 2.0 * k2[b] + 2.0 * k3[b] + k4[b])


def rk4_ensemble(x0s, ps, u, reads, dt, steps, out):
    """Integrate each member: ``x0s : (E, D)``, ``ps : (E, K)``, ``out : (E, steps+1, D)``,
    all with inputs ``u : (steps+1, U)``."""
    for e in range(x0s.shape[0]):
        rk4_trajectory(x0s[e], ps[e], u, reads, dt, steps, out[e])
