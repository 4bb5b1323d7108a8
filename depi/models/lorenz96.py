"""Lorenz96: dx_a/dt = x_{a-1} (x_{a+1} - x_{a-2}) - x_a + f, indices cyclic mod D.

One parameter, the forcing f (the paper's twin experiment uses f = 8.17, chaotic for
D = 20). F_a reads x_{a-2}, x_{a-1}, x_a, x_{a+1}, so a change of x_a touches the four
components a-1, a, a+1, a+2 of g at two time intervals: the paper's 8 model terms.
No known inputs (u is empty).
"""

import sys

import numpy as np

from depi._jit import jit
from depi.models.base import model_from_module, register

NAME = "lorenz96"
PARAMETERS = {"f": (0.0, 20.0)}
MIN_D = 4


def reads(D):
    """``(D, 4)``: F_b reads components b-2, b-1, b, b+1 (mod D)."""
    b = np.arange(D)
    return np.stack([(b - 2) % D, (b - 1) % D, b, (b + 1) % D], axis=1).astype(np.int64)


@jit
def component(x, p, u, b, reads):
    return x[reads[b, 1]] * (x[reads[b, 3]] - x[reads[b, 0]]) - x[b] + p[0]


@jit
def component_grad(x, p, u, b, reads, dx, dp):
    dx[0] = -x[reads[b, 1]]
    dx[1] = x[reads[b, 3]] - x[reads[b, 0]]
    dx[2] = -1.0
    dx[3] = x[reads[b, 1]]
    dp[0] = 1.0


MODEL = register(model_from_module(sys.modules[__name__]))
