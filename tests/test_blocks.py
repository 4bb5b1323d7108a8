"""The block kernel's pieces against direct computations (depi.kernels.blocks): its
partitions, the block factors against dense Cholesky factors of the Hessian's principal
submatrices, and a block's sub-window potential against the whole window's A0."""

import numpy as np
import pytest
from conftest import random_problem

from depi import sampler
from depi.gauss_newton import gauss_newton_matrix
from depi.kernels import banded, blocks
from depi.kernels.banded import band_gap
from depi.models import get_model
from depi.problem import Observations, Problem
from depi.sampler import SamplerSettings


@pytest.mark.parametrize("m1, rows, offsets", [(11, 4, 2), (13, 4, 3), (81, 80, 4), (5, 80, 4), (321, 80, 4)])
def test_partitions_cover_the_window_with_shifted_boundaries(m1, rows, offsets):
    starts, counts = blocks.partition_starts(m1, rows, offsets)
    assert starts.shape[0] == counts.shape[0] == offsets
    inner = []
    for j in range(offsets):
        s = starts[j, : counts[j] + 1]
        assert s[0] == 0 and s[-1] == m1 and np.all(np.diff(s) >= 1) and np.all(np.diff(s) <= rows)
        assert np.all(starts[j, counts[j] + 1 :] == m1)
        h = (j * rows) // offsets
        assert set(s[1:-1]) == {a for a in range(h, m1, rows) if 0 < a < m1}
        inner.append(set(s[1:-1]))
    if m1 > rows:  # no boundary is shared by every partition
        assert not set.intersection(*inner)


def dense(band):
    """The symmetric matrix whose lower band ``band`` holds (band[i, d] = A[i, i - d])."""
    N, w1 = band.shape
    A = np.zeros((N, N))
    for d in range(w1):
        i = np.arange(d, N)
        A[i, i - d] = A[i - d, i] = band[d:, d]
    return A


def factor_from_layout(cols, near, far):
    """Dense L from the forward-solve layout (cols[j, t] = L[j + d, j] for the kept offsets)."""
    N, nk = cols.shape
    L = np.zeros((N, N))
    kept = [d for d in range(nk + far - near - 1) if d <= near or d >= far]
    for t, d in enumerate(kept):
        j = np.arange(N - d)
        L[j + d, j] = cols[: N - d, t]
    return L


@pytest.fixture(scope="module")
def hessian():
    problem = random_problem("lorenz96", 6, 12, 4)
    rng = np.random.default_rng(3)
    path = rng.normal(0.0, 3.0, size=(problem.m + 1, problem.D))
    band, border = gauss_newton_matrix(problem, path, np.array([8.0]))
    state = blocks.init(problem, SamplerSettings(kernel="blocks", hmc_adaptation="dual-averaging"))
    return problem, state._replace(band=band, border=border)


def test_a_large_hessians_block_factors_are_kept_in_float32(hessian, monkeypatch):
    """Above banded.FLOAT32_ENTRIES the block factors are the float64 ones rounded (as the
    default kernel's band, depi.kernels.banded.kept_band); V and Lc stay float64."""
    problem, state = hessian
    wide = blocks.factors(state, problem.D, rows=4, offsets=3)
    monkeypatch.setattr(banded, "FLOAT32_ENTRIES", state.band.size - 1)
    small = blocks.factors(state, problem.D, rows=4, offsets=3)
    assert wide.cols.dtype == wide.rowb.dtype == np.float64
    assert small.cols.dtype == small.rowb.dtype == np.float32 and small.V.dtype == small.Lc.dtype == np.float64
    np.testing.assert_array_equal(small.cols, wide.cols.astype(np.float32))
    np.testing.assert_array_equal(small.rowb, wide.rowb.astype(np.float32))


def test_block_factors_are_the_principal_submatrices_factors(hessian):
    problem, state = hessian
    D, N = problem.D, (problem.m + 1) * problem.D
    fac = blocks.factors(state, D, rows=4, offsets=3)
    H = dense(state.band)
    assert (fac.near, fac.far) == (state.band.shape[1] - 1, state.band.shape[1])  # no gap without a drop
    for j in range(3):
        L = factor_from_layout(fac.cols[j], fac.near, fac.far)
        s = fac.starts[j, : fac.counts[j] + 1]
        seen = np.zeros((N, N), bool)
        for a, b in zip(s[:-1], s[1:]):
            lo, hi = a * D, b * D
            seen[lo:hi, lo:hi] = True
            np.testing.assert_allclose(L[lo:hi, lo:hi] @ L[lo:hi, lo:hi].T, H[lo:hi, lo:hi], rtol=1e-10, atol=1e-8)
        assert np.all(L[~seen] == 0.0)  # block-diagonal: nothing couples two blocks
        # the backward layout holds the same factor, last row first: rowb[N - 1 - i, w - d] = L[i, i - d]
        w = fac.near
        Lb = np.zeros((N, N))
        for i in range(N):
            for d in range(min(w, i) + 1):
                Lb[i, i - d] = fac.rowb[j, N - 1 - i, w - d]
        np.testing.assert_array_equal(Lb, L)
    # the parameters' move: the path's regression on them and their marginal precision (the Schur complement)
    B, C = state.border[:N], state.border[N:]
    V = -np.linalg.solve(H, B)
    np.testing.assert_allclose(fac.V, V, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fac.Lc @ fac.Lc.T, C - B.T @ np.linalg.solve(H, B), rtol=1e-9)


def test_block_factors_with_a_drop_leave_a_gap(hessian):
    problem, state = hessian
    whole = blocks.factors(state, problem.D, 4, 3)
    fac = blocks.factors(state, problem.D, 4, 3, drop=0.3)
    assert fac.far - fac.near > 1 and band_gap(np.ascontiguousarray(fac.cols[0])) != band_gap(whole.cols[0])
    for j in range(3):
        L = factor_from_layout(fac.cols[j], fac.near, fac.far)
        Lw = factor_from_layout(whole.cols[j], whole.near, whole.far)
        assert np.all(np.diag(L) > 0)
        kept = L != 0.0
        np.testing.assert_array_equal(L[kept], Lw[kept])  # the kept entries are the exact factor's


def test_a_block_potential_is_the_whole_actions_change(hessian):
    """A0 of the sub-window [a - 1, b + 1) changes exactly as the whole window's A0 when
    rows [a, b) move, and its gradient there is the whole gradient's."""
    problem, _ = hessian
    kernels = problem.model.kernels
    rng = np.random.default_rng(8)
    path = rng.normal(0.0, 3.0, size=(problem.m + 1, problem.D))
    params = np.array([8.0])
    m1 = problem.m + 1
    for a, b in ((0, 4), (4, 8), (9, m1), (0, m1)):
        moved = path.copy()
        moved[a:b] += rng.normal(0.0, 0.5, size=(b - a, problem.D))
        r0, r1 = max(a - 1, 0), min(b + 1, m1)
        sub = kernels.block_target(problem.target, r0, r1)
        whole = [problem.action(x, params) for x in (path, moved)]
        part = [sum(kernels.action_parts(np.ascontiguousarray(x[r0:r1]), params, sub)) for x in (path, moved)]
        assert part[1] - part[0] == pytest.approx(whole[1] - whole[0], rel=1e-12, abs=1e-9)
        g_whole, g_part = np.zeros((m1, problem.D)), np.zeros((r1 - r0, problem.D))
        kernels.action_gradient(moved, params, problem.target, g_whole, np.zeros(1))
        kernels.action_gradient(np.ascontiguousarray(moved[r0:r1]), params, sub, g_part, np.zeros(1))
        np.testing.assert_allclose(g_part[a - r0 : b - r0], g_whole[a:b], rtol=1e-12, atol=1e-9)


def with_mask(mask):
    """A Lorenz96 problem observing ``mask`` ((m + 1, D) bool)."""
    y = np.where(mask, 1.0, np.nan)
    return Problem(get_model("lorenz96"), Observations(y, mask, 0.05), Rm=8.0, Rf=100.0, measurement="gaussian")


def test_a_window_past_its_data_is_refused_by_name():
    """The prediction experiment's window (data to n = 80 every other row, 40 rows after
    it): refused, naming the kernel, the rows and the kernel that samples them; a window
    whose last row falls between observations (a stride of 2, an odd m) is not."""
    settings = SamplerSettings(kernel="blocks", hmc_adaptation="dual-averaging")
    mask = np.zeros((121, 6), bool)
    mask[0:81:2, ::2] = True
    with pytest.raises(ValueError, match=r"kernel: blocks .* last 40 rows .*n = 80.*\(2 rows\); use kernel: hmc"):
        blocks.init(with_mask(mask), settings)
    assert blocks.past_the_data(mask) == (40, 2)
    short = np.zeros((82, 6), bool)
    short[0:82:2, ::2] = True
    assert blocks.past_the_data(short) == (1, 2)
    assert blocks.init(with_mask(short), settings).step[0] == settings.hmc_step


def test_the_refusal_comes_before_the_seeding(monkeypatch):
    """init_state initialises the kernels first: a refused window costs no relaxation."""
    def seeded(*args, **kwargs):
        raise AssertionError("the seeding ran before the kernel's refusal")

    monkeypatch.setattr(sampler, "seed_by_relaxation", seeded)
    mask = np.zeros((121, 6), bool)
    mask[0:81:2, ::2] = True
    settings = SamplerSettings(kernel="blocks", burnin="relax", hmc_adaptation="dual-averaging")
    with pytest.raises(ValueError, match="kernel: blocks cannot sample a window that runs past its data"):
        sampler.init_state(with_mask(mask), settings, 0)
