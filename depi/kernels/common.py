"""Model-independent jitted pieces shared by the kernels: the trapezoidal residual, the
measurement term of one observed value, and the annealing schedule.

Measurement term of one observed value y at path value x (``kind``):
  0, Gaussian:    (Rm/2) (y - x)^2
  1, Lorentzian:  4 log(1 + (Rm/2) (y - x)^2)   (from P(z) ~ 1/(1 + z^2)^4)
"""

import numpy as np

from depi._jit import jit

GAUSSIAN = 0
LORENTZIAN = 1
MEASUREMENTS = {"gaussian": GAUSSIAN, "lorentzian": LORENTZIAN}


@jit
def gterm(x_next, x_cur, F_next, F_cur, hdt):
    """One component of g(n) = x(n+1) - x(n) - dt/2 [F(x(n+1)) + F(x(n))], hdt = dt/2.

    Every kernel computes g through this one expression, so cached and recomputed
    values are bit-identical.
    """
    return (x_next - x_cur) - hdt * (F_next + F_cur)


@jit
def measurement_site(y, x, Rm, kind):
    r = y - x
    if kind == GAUSSIAN:
        return 0.5 * Rm * r * r
    return 4.0 * np.log1p(0.5 * Rm * r * r)


@jit
def measurement_site_grad(y, x, Rm, kind):
    """d/dx of :func:`measurement_site`."""
    r = x - y
    if kind == GAUSSIAN:
        return Rm * r
    return 4.0 * Rm * r / (1.0 + 0.5 * Rm * r * r)


@jit
def beta_at(sweep, beta0, anneal_sweeps):
    """Annealing factor at a (0-based) sweep: beta0 at sweep 0, multiplied by a constant
    factor every sweep, exactly 1 from sweep ``anneal_sweeps - 1`` on."""
    if sweep >= anneal_sweeps - 1:
        return 1.0
    return beta0 ** (1.0 - sweep / (anneal_sweeps - 1.0))
