"""Model-independent pieces shared by the kernels: the problem's arrays packed once
(:class:`Target`), the trapezoidal residual, the measurement term of one observed value,
and the annealing factor.

Measurement term of one observed value y at path value x (``kind``):
  0, Gaussian:    (Rm/2) (y - x)^2
  1, Lorentzian:  4 log(1 + (Rm/2) (y - x)^2)   (from P(z) ~ 1/(1 + z^2)^4)
"""

from typing import NamedTuple

import numpy as np

from depi._jit import jit

GAUSSIAN = 0
LORENTZIAN = 1
MEASUREMENTS = {"gaussian": GAUSSIAN, "lorentzian": LORENTZIAN}


class Target(NamedTuple):
    """Everything A0 reads, packed once (built by :attr:`depi.problem.Problem.target`);
    kernels take it as one argument and unpack it once per call.

    y : (m+1, D) observations, 0 where unobserved;  mask : (m+1, D) bool;
    observed : (D,) bool, components observed at least once;  reads : (D, R) int64,
    the components each F_b reads;  touch : (D, W) int64, the components whose F_b read
    x_a (-1 padded), ntouch : (D,) how many;  lo, hi : (K,) parameter bounds;
    Rm : (D,) each component's measurement weight (read where observed only);
    Rf : the model weight's scale (beta Rf while annealing) and wf : (D,) each
    component's share, so g_b's weight is Rf wf_b (a scalar Rf is that Rf with wf = 1,
    which changes no bit);  u : (m+1, U) known inputs at the grid times;
    hdt : dt / 2;  kind : :data:`GAUSSIAN` or :data:`LORENTZIAN`;  order : (D,) int64,
    the position of each component within a time row of the gradient kernels' flat
    coordinates and mass-matrix band (:func:`depi.kernels.banded.band_order`).
    """

    y: np.ndarray
    mask: np.ndarray
    observed: np.ndarray
    reads: np.ndarray
    touch: np.ndarray
    ntouch: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    Rm: np.ndarray
    Rf: float
    wf: np.ndarray
    u: np.ndarray
    hdt: float
    kind: int
    order: np.ndarray


class Leapfrog(NamedTuple):
    """A gradient kernel's trajectory settings: ``n`` leapfrog steps, or with ``time`` > 0
    ceil(time / eps0) of them (:func:`depi.kernels.hmc.leapfrog_steps`); each transition's
    step drawn in eps0 (1 +- ``jitter``). With ``split`` the steps are the split
    integrator's (``hmc_integrator: split``, :func:`depi.kernels.hmc.hmc_propose`), and
    eps0 adapts to at most ``max_step``."""

    n: int
    time: float
    jitter: float
    split: bool = False
    max_step: float = float("inf")


class Schedule(NamedTuple):
    """One phase's schedule as a kernel sees it (built by :mod:`depi.schedule`).

    Sweep s (numbered globally) runs at beta = ``beta_at(s - start, beta0, anneal)``
    (``anneal`` = 0: beta = 1). With ``adapt``, step sizes adapt after every sweep s with
    (s + 1) % ``adapt_every`` == 0, each towards ``target_accept`` with log-step gain
    ``adapt_gain``; with ``dual_averaging`` (gradient kernels' warm-up,
    ``hmc_adaptation``), the step adapts after every transition by Nesterov dual
    averaging instead (:func:`depi.kernels.hmc.hmc_adapt`).
    """

    start: int
    beta0: float
    anneal: int
    adapt: bool
    adapt_every: int
    adapt_gain: float
    target_accept: float
    dual_averaging: bool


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
