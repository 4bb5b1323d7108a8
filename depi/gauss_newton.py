"""The Gauss-Newton Hessian of A0, factored: the HMC/MALA mass matrix and the
Levenberg-Marquardt relaxation's linear solves.

H = J^T diag(beta Rf_b) J + diag(measurement curvature) + ridge I, J = dg/dz, is banded
in the path (time-major, the components within a row in the order of
:func:`depi.kernels.banded.band_order`: bandwidth D + the widest residual's spread, from
the model's ``reads``) with a dense border for the parameters; :func:`gauss_newton_factor` assembles it (the model's jitted kernel) and
factors it (:mod:`depi.kernels.banded`), :func:`solve` applies H^-1, and
:func:`mass_matrix` keeps a large factor's band in float32 for the gradient kernels.
"""

from __future__ import annotations

import logging

import numpy as np

from depi.kernels.banded import (
    band_cholesky,
    border_cholesky,
    column_scale,
    columns,
    gap,
    kept_band,
    rows_backward,
    solve_lower,
    solve_upper,
)
from depi.problem import Problem

log = logging.getLogger(__name__)

def gauss_newton_factor(problem: Problem, path, params, ridge: float = 0.0, beta: float = 1.0, drop: float = 0.0):
    """(band, border): the bordered band Cholesky factor (:mod:`depi.kernels.banded`) of
    the Gauss-Newton Hessian of A0 at (path, params), with the model weights Rf -> beta Rf
    (with ``drop`` > 0, a mass matrix's factor with a gap: :func:`factor`)."""
    return factor(*gauss_newton_matrix(problem, path, params, ridge, beta), drop=drop, period=problem.D)


def gauss_newton_matrix(problem: Problem, path, params, ridge: float = 0.0, beta: float = 1.0):
    """(band, border): the Gauss-Newton Hessian itself (not factored) in the storage of
    :func:`factor`'s input: A's lower band, and ``border`` (N + K, K) with B in its first N
    rows and C in its last K. Sums of these are the Hessian summed (the warm-up's
    averaged mass matrix, :func:`depi.sampler.sample`)."""
    N, K = (problem.m + 1) * problem.D, problem.K
    band = np.zeros((N, problem.band[1] + 1))
    border = np.zeros((N + K, K))
    C = np.zeros((K, K))
    target = problem.target._replace(Rf=float(beta * problem.target.Rf))
    problem.model.kernels.gauss_newton(problem.check_path(path), problem.check_params(params), target, float(ridge),
                                       band, border, C)  # fmt: skip
    border[N:] = C
    return band, border


def factor(band: np.ndarray, border: np.ndarray, drop: float = 0.0, period: int = 0):
    """(band, border): the factor of the matrix :func:`gauss_newton_matrix` stores (new
    arrays; the input is left as it is).

    With ``drop`` > 0 (a mass matrix: ``hmc_factor_drop``) and ``period`` = D, the band L_A
    keeps the offsets 0..s and D - s..w alone (:func:`gap`: the smallest s for which every
    entry left out is below ``drop`` sqrt(L_ii L_jj)), and W and L_S are made from that
    L_A. In time-major order offset d joins a value to the value d positions before it in
    its own time row and to the one D - d positions after it in the previous row, so the
    gap is the entries between components at least s + 1 positions apart within a row;
    on a model whose components couple locally (Lorenz96) they decay geometrically with
    that distance. L is then the exact factor of another symmetric positive definite
    matrix M near the Gauss-Newton Hessian H, every use of the mass matrix is of that M,
    so HMC stays exact, and the solves cost N (2 s + w - D + 2) instead of N (w + 1).
    Should the border's Schur complement not be positive definite with the gap, the
    factor is the whole band's."""
    L = band.copy()
    try:
        band_cholesky(L)
        kept = gap(column_scale(L), int(period), float(drop)) if drop > 0.0 else None
        if kept is not None:
            gapped = L.copy()
            gapped[:, kept[0] + 1 : kept[1]] = 0.0
            try:
                B = _border(gapped, border)
            except ValueError:
                log.warning("HMC mass matrix: with the band's offsets %d..%d dropped (hmc_factor_drop %g) the factor "
                            "is not positive definite; the whole band is kept", kept[0] + 1, kept[1] - 1, drop)  # fmt: skip
            else:
                w = band.shape[1] - 1
                log.info("HMC mass matrix: the factor keeps band offsets 0..%d and %d..%d (entries below %g of their "
                         "diagonal dropped): %d of %d per row", kept[0], kept[1], w, drop,
                         w + 1 - (kept[1] - kept[0] - 1), w + 1)  # fmt: skip
                return gapped, B
        return L, _border(L, border)
    except ValueError:
        raise ValueError(
            "HMC preconditioner: the Gauss-Newton Hessian of A0 is singular here (is some component or parameter "
            "not constrained by the data and the model?); use kernel: metropolis"
        ) from None


def _border(L: np.ndarray, border: np.ndarray) -> np.ndarray:
    """The factored border (W, L_S) for the factored band L (new array; raises ValueError
    where C - W^T W is not positive definite)."""
    N = L.shape[0]
    B = border.copy()  # its last K rows: L_S on return (border_cholesky writes them all)
    border_cholesky(L, B, border[N:].copy())
    return B


def mass_matrix(band: np.ndarray, border: np.ndarray):
    """(band, border) as the gradient kernels keep their mass matrix's factor: the band
    L_A rounded to float32 where it has more than
    :data:`depi.kernels.banded.FLOAT32_ENTRIES` entries, else as it is
    (:func:`depi.kernels.banded.kept_band`). The triangular solves stream the band's two
    layouts from memory at every leapfrog step once they outgrow the cache, so float32
    halves that traffic: 1.42 times
    faster per transition at D = 200, m = 320 (1.76 against 2.49 s,
    ``benchmarks/bench_solves.py``). The solves still compute in float64. HMC stays exact:
    the rounded L_A with the float64 border W and L_S is the factor of another symmetric
    positive definite matrix M (L_A's diagonal stays positive), within about 1e-7 of the
    Gauss-Newton Hessian, and every use of the factor (momenta, kinetic energy,
    velocities, the reflections at bounds) is of that one M."""
    return kept_band(band), border


def solve(band: np.ndarray, border: np.ndarray, v: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """H^-1 v for the factor (band, border) of H, with v and the result (new) in the
    natural order (path.ravel(), params); ``idx`` = :func:`to_band` of the problem."""
    out = np.empty(len(idx))
    out[idx] = v
    solve_lower(columns(band), border, out)
    solve_upper(rows_backward(band), border, out)
    return out[idx]


def to_band(problem: Problem) -> np.ndarray:
    """(N + K,) int64: the band's index of each value of z = (path.ravel(), params), so
    that a matrix H_band over the band's order is H = H_band[np.ix_(idx, idx)] over z."""
    m1, D = problem.m + 1, problem.D
    order = problem.target.order
    idx = (np.arange(m1)[:, None] * D + order[None, :]).ravel()
    return np.concatenate([idx, m1 * D + np.arange(problem.K)])
