"""The mass matrix's factor with a gap in its band (``hmc_factor_drop``,
:func:`depi.gauss_newton.factor`): which offsets it leaves out, and that it is the exact
factor of one symmetric positive definite matrix whose border is the Gauss-Newton
Hessian's own."""

import logging

import numpy as np
import pytest
from conftest import random_problem
from naive import dense_from_factor

from depi import gauss_newton
from depi.kernels import banded


def hessian(H_band, H_border):
    N, w1 = H_band.shape
    K = H_border.shape[1]
    H = np.zeros((N + K, N + K))
    for i in range(N):
        for d in range(min(w1 - 1, i) + 1):
            H[i, i - d] = H[i - d, i] = H_band[i, d]
    H[:N, N:] = H_border[:N]
    H[N:, :N] = H_border[:N].T
    H[N:, N:] = H_border[N:]
    return H


@pytest.fixture(scope="module")
def wide():
    """Lorenz96 at D = 60 (band 68 wide), at the observations: its factor's entries decay
    with the components' distance within a time row."""
    problem = random_problem("lorenz96", 60, 6, 3, Rf=100.0)
    path = np.where(problem.obs.mask, problem.obs.y, 0.0)
    return problem, gauss_newton.gauss_newton_matrix(problem, path, np.array([8.0]))


@pytest.mark.parametrize("drop", [0.05, 0.01, 0.001])
def test_the_gap_is_the_widest_whose_entries_are_all_below_drop(wide, drop):
    problem, (H_band, H_border) = wide
    D = problem.D
    exact, _ = gauss_newton.factor(H_band, H_border)
    scale = banded.column_scale(exact)
    band, border = gauss_newton.factor(H_band, H_border, drop=drop, period=D)
    layout = banded.columns(band)
    s = layout.near
    assert layout.far == D - s and s + 1 < D - s  # a gap, the offsets s + 1 .. D - s - 1
    assert scale[s + 1 : D - s].max() < drop  # every entry left out is below drop ...
    assert scale[s : D - s + 1].max() >= drop  # ... and one more offset on either side would not be
    # The kept offsets are the whole factor's L_A, the gap zero.
    np.testing.assert_array_equal(band[:, : s + 1], exact[:, : s + 1])
    np.testing.assert_array_equal(band[:, D - s :], exact[:, D - s :])
    assert not band[:, s + 1 : D - s].any()


def test_the_gapped_factor_is_exact_for_a_matrix_with_the_hessians_border(wide):
    problem, (H_band, H_border) = wide
    N = H_band.shape[0]
    H = hessian(H_band, H_border)
    band, border = gauss_newton.factor(H_band, H_border, drop=0.01, period=problem.D)
    L = dense_from_factor(band, border)
    M = L @ L.T
    np.testing.assert_allclose(M[:N, N:], H[:N, N:], rtol=1e-9, atol=1e-9 * np.abs(H).max())
    np.testing.assert_allclose(M[N:, N:], H[N:, N:], rtol=1e-9)
    assert np.linalg.eigvalsh(M).min() > 0
    # It is another matrix than H (the gap's entries are not zero in H's factor), near it.
    ev = np.linalg.eigvals(np.linalg.solve(M, H)).real
    assert not np.allclose(ev, 1.0, atol=1e-6)
    assert 0.5 < ev.min() <= ev.max() < 2.0, (ev.min(), ev.max())


def test_no_drop_and_a_small_period_keep_the_whole_band(wide):
    problem, (H_band, H_border) = wide
    exact = gauss_newton.factor(H_band, H_border)
    for kwargs in (dict(drop=0.0, period=problem.D), dict(drop=0.01, period=4)):
        band, border = gauss_newton.factor(H_band, H_border, **kwargs)
        np.testing.assert_array_equal(band, exact[0])
        np.testing.assert_array_equal(border, exact[1])
        assert banded.columns(band).values.shape == band.shape


def test_a_gap_that_breaks_the_border_keeps_the_whole_band(caplog):
    """C - W^T W positive definite for the whole band's W but not for the gapped L_A's:
    the factor is the whole band's, and the log says so."""
    rng = np.random.default_rng(4)
    N, w, K, D = 40, 12, 1, 10
    L = np.zeros((N, N))
    for i in range(N):
        L[i, i] = 1.0
        for d in range(1, min(w, i) + 1):
            L[i, i - d] = 0.3 * rng.normal()
    A = L @ L.T
    B = A @ rng.normal(size=(N, K))  # W = L^{-1} B = L^T u: large
    W = np.linalg.solve(L, B)
    C = W.T @ W + 1e-8 * np.eye(K)
    H_band = np.array([[A[i, i - d] if d <= i else 0.0 for d in range(w + 1)] for i in range(N)])
    H_border = np.vstack([B, C])
    exact = gauss_newton.factor(H_band, H_border)
    with caplog.at_level(logging.WARNING, logger="depi.gauss_newton"):
        band, border = gauss_newton.factor(H_band, H_border, drop=0.99, period=D)
    assert "the whole band is kept" in caplog.text
    np.testing.assert_array_equal(band, exact[0])
    np.testing.assert_array_equal(border, exact[1])
