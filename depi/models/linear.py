"""A linear test model whose path posterior is exactly Gaussian.

dx_b/dt = -x_b + u x_{b+1} - v x_{b-1} + p, indices cyclic mod D, u = 0.6, v = 0.3.

(Unequal couplings: with u = v, the mode x_{b-1} = x_{b+1} of two unobserved neighbours
would cancel in F and be unobservable, leaving an improper posterior.)

F is affine in (x, p) jointly, so the trapezoidal g is affine in (path, p) and the
Gaussian action A0 is quadratic: the posterior is Gaussian with covariance H^-1 for the
Hessian H of A0, which tests solve exactly. (Within the default bounds of p, the
uniform prior's truncation is many posterior standard deviations away.)
"""

import sys

import numpy as np

from depi._jit import jit
from depi.models.base import model_from_module, register

NAME = "linear"
PARAMETERS = {"p": (-50.0, 50.0)}
MIN_D = 3
UP, DOWN = 0.6, 0.3


def reads(D):
    """``(D, 3)``: F_b reads components b-1, b, b+1 (mod D)."""
    b = np.arange(D)
    return np.stack([(b - 1) % D, b, (b + 1) % D], axis=1).astype(np.int64)


@jit
def component(x, p, u, b, reads):
    return -x[b] + UP * x[reads[b, 2]] - DOWN * x[reads[b, 0]] + p[0]


@jit
def component_grad(x, p, u, b, reads, dx, dp):
    dx[0] = -DOWN
    dx[1] = -1.0
    dx[2] = UP
    dp[0] = 1.0


MODEL = register(model_from_module(sys.modules[__name__]))
