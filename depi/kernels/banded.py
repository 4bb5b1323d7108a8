"""Cholesky factors of symmetric positive definite band matrices with a dense border.

The Gauss-Newton Hessian of A0 over z = (path in time-major order, parameters) is a band
matrix (x(n) couples only with x(n-1), x(n), x(n+1): lower bandwidth ``w`` = 2D - 1)
bordered by K dense rows and columns for the parameters, which every model term reads:

    H = [[A, B], [B^T, C]],   A : (N, N) band,  B : (N, K),  C : (K, K).

Its factor H = L L^T is L = [[L_A, 0], [W^T, L_S]] with A = L_A L_A^T, W = L_A^{-1} B and
L_S L_S^T = C - W^T W. Storage: ``band[i, j] = L_A[i, i - j]`` for j = 0..w (lower band
rows), ``border`` is (N + K, K): W in the first N rows, L_S in the last K. The
triangular solves read L_A in two other layouts made from it once per factor
(:func:`columns` for the forward solve, :func:`rows_backward` for the backward one), in
which both are contiguous vector updates and both read their layout in memory order.
The layouts take the band's dtype: a large mass matrix keeps its band in float32
(:func:`kept_band`, for :func:`depi.gauss_newton.mass_matrix` and the block kernel's
factors), and the solves then read float32 entries and compute in float64.
Cost: factor O(N w^2), each triangular solve O(N w). Not model-specific: plain jit.

A band with a gap (:class:`Layout`): a mass matrix's factor may keep only the offsets
0..near and far..w of its band, the columns between them set to zero
(:func:`depi.gauss_newton.factor` with ``drop``: the entries between a time row's
neighbours in the same and the previous row, which decay with the components' distance
on a local model). L_A is then the factor of another symmetric positive definite
matrix, and W, L_S are made from that L_A, so L = [[L_A, 0], [W^T, L_S]] factors one
matrix exactly. The layouts store the kept offsets alone, and the solves cost
O(N (near + 1 + w - far + 1)) instead of O(N w). A band without an all-zero column has
no gap, and its layouts and solves are the full band's, operation for operation.

The band's order of the path values (:func:`band_order`): time-major, and within a time
row the components in an order that keeps the components of each residual g_b close,
which sets w. Lorenz96's F_b reads b-2 .. b+1 cyclically, so in the natural order g_0
couples components 0 and D-1 and w = 2D - 1; in the reverse Cuthill-McKee order of that
coupling w = D + 8.
"""

from typing import NamedTuple

import numpy as np

from depi._jit import jit


class Layout(NamedTuple):
    """A solve layout of L_A (:func:`columns`, :func:`rows_backward`) over the band
    offsets it keeps, 0..near and far..w (no gap: near = w, far = w + 1)."""

    values: np.ndarray  # (N, near + 1 + w - far + 1) in the band's dtype
    near: int
    far: int


#: A mass matrix's band factor with more entries than this (N (w + 1); 8 MB in float64,
#: 16 MB for its two solve layouts, the L3 cache's size here) is kept in float32
#: (:func:`kept_band`). Below it the solves run from the cache and float32 saves nothing.
FLOAT32_ENTRIES = 1 << 20


def kept_band(band: np.ndarray) -> np.ndarray:
    """``band`` rounded to float32 where it has more than :data:`FLOAT32_ENTRIES` entries,
    else as it is: the factor the gradient kernels keep (the triangular solves stream it
    from memory at every leapfrog step once it outgrows the cache, so float32 halves that
    traffic). Rounded, it is the factor of another symmetric positive definite matrix (its
    diagonal stays positive), so a kernel that uses it for every one of its mass matrix's
    roles stays exact."""
    return band.astype(np.float32) if band.size > FLOAT32_ENTRIES else band


def band_order(reads: np.ndarray) -> tuple[np.ndarray, int]:
    """(order, w): ``order[a]``, the position of component a within a time row of the
    band (flat index n D + order[a]), and the lower bandwidth w of the Gauss-Newton
    Hessian in that order. Residual g_b(n) couples the values of its stencil S_b = {b} and
    the components F_b reads, at n and n + 1, so w = D + max_b (spread of S_b's positions).
    The reverse Cuthill-McKee order of the components' coupling graph (scipy) where it
    narrows the band, else the natural order (kept on a tie: the same factor bit for bit)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    reads = np.asarray(reads, dtype=np.int64)
    D = reads.shape[0]
    stencils = [np.unique(np.concatenate([[b], reads[b]])) for b in range(D)]

    def width(order):
        return D + max(int(order[S].max() - order[S].min()) for S in stencils)

    natural = np.arange(D, dtype=np.int64)
    rows = np.concatenate([np.repeat(S, S.size) for S in stencils])
    cols = np.concatenate([np.tile(S, S.size) for S in stencils])
    graph = coo_matrix((np.ones(rows.size), (rows, cols)), shape=(D, D)).tocsr()
    perm = reverse_cuthill_mckee(graph, symmetric_mode=True)
    rcm = np.empty(D, dtype=np.int64)
    rcm[perm] = np.arange(D)
    order = rcm if width(rcm) < width(natural) else natural
    return order, width(order)


@jit
def band_cholesky(band):
    """In place: the lower band of A (``band[i, j] = A[i, i - j]``) becomes that of L_A.
    Raises if A is not positive definite."""
    if not band_cholesky_checked(band):
        raise ValueError("band_cholesky: matrix is not positive definite")


@jit
def band_cholesky_checked(band):
    """:func:`band_cholesky` returning whether A is positive definite (False: ``band`` is
    left part-factored) instead of raising."""
    N, w1 = band.shape
    w = w1 - 1
    for i in range(N):
        for j in range(max(0, i - w), i + 1):
            # L[i, j] = (A[i, j] - sum_k L[i, k] L[j, k]) / L[j, j], k < j in both bands.
            s = band[i, i - j]
            for k in range(max(0, i - w), j):
                s -= band[i, i - k] * band[j, j - k]
            if j < i:
                band[i, i - j] = s / band[j, 0]
            else:
                if not s > 0.0:
                    return False
                band[i, 0] = np.sqrt(s)
    return True


@jit
def zero_column(band, k):
    for i in range(band.shape[0]):
        if band[i, k] != 0.0:
            return False
    return True


@jit
def band_gap(band):
    """(near, far): the band's first run of all-zero columns (offsets) is near + 1 ..
    far - 1; no such column: (w, w + 1)."""
    w = band.shape[1] - 1
    for k in range(1, w + 1):
        if zero_column(band, k):
            far = k + 1
            while far <= w and zero_column(band, far):
                far += 1
            return k - 1, far
    return w, w + 1


@jit
def column_scale(band):
    """(w + 1,): for each offset d of a factor's band, the largest |L_A[i, i - d]| /
    sqrt(L_A[i, i] L_A[i - d, i - d]) over its rows (1 at d = 0)."""
    N, w1 = band.shape
    out = np.zeros(w1)
    for i in range(N):
        for d in range(min(w1 - 1, i) + 1):
            r = abs(band[i, d]) / np.sqrt(band[i, 0] * band[i - d, 0])
            if r > out[d]:
                out[d] = r
    return out


def gap(scale: np.ndarray, D: int, drop: float):
    """(near, far) = (s, D - s) for the smallest s >= 0 whose gap, the band offsets s + 1 ..
    D - s - 1 (at most w), has every ``scale`` (:func:`column_scale`)
    below ``drop``; None if no s leaves a gap."""
    w = len(scale) - 1
    for s in range(D):
        hi = min(D - s - 1, w)
        if hi < s + 1:
            return None
        if scale[s + 1 : hi + 1].max() < drop:
            return s, min(D - s, w + 1)
    return None


@jit
def columns(band):
    """The factor's column layout, for the forward solve: ``cols[j, t] = L_A[j + d, j]``
    (column j from its diagonal down, contiguous) for the kept offsets d (t = d for d <=
    near, t = near + 1 + d - far for d >= far; :func:`band_gap`), in the band's dtype."""
    N, w1 = band.shape
    w = w1 - 1
    near, far = band_gap(band)
    cols = np.zeros((N, near + 1 + w - far + 1), band.dtype)
    for i in range(N):
        for j in range(min(w, i) + 1):
            if j <= near:
                cols[i - j, j] = band[i, j]
            elif j >= far:
                cols[i - j, near + 1 + j - far] = band[i, j]
    return Layout(cols, near, far)


@jit
def rows_backward(band):
    """The factor's row layout for the backward solve, last row first and each row in
    ascending columns over the kept offsets d (:func:`band_gap`): ``rowb[N - 1 - i, w -
    d] = L_A[i, i - d]`` for d >= far, then ``rowb[N - 1 - i, w - far + 1 + near - d]``
    for d <= near, the diagonal last (0 left of column 0), in the band's dtype. Without a
    gap that is ``rowb[N - 1 - i, k] = L_A[i, i - w + k]``. The backward solve visits the
    rows from the last up, so it streams this layout forwards through memory (faster
    than the rows in their own order once the factor is larger than the cache: 7.8
    against 10.5 ms at D = 200, m = 320, README: Scaling), with the same operations in
    the same order."""
    N, w1 = band.shape
    w = w1 - 1
    near, far = band_gap(band)
    a = w - far + 1
    rowb = np.zeros((N, a + near + 1), band.dtype)
    for i in range(N):
        for j in range(min(w, i) + 1):
            if j >= far:
                rowb[N - 1 - i, w - j] = band[i, j]
            elif j <= near:
                rowb[N - 1 - i, a + near - j] = band[i, j]
    return Layout(rowb, near, far)


@jit
def layout_width(layout):
    """w, the band's lower bandwidth, of a :class:`Layout`."""
    return layout.values.shape[1] + layout.far - layout.near - 2


@jit
def band_solve_lower(layout, v):
    """In place: v <- L_A^{-1} v, from the column layout (:func:`columns`).

    Column-oriented: once x_j is known it is removed from the next entries its column
    keeps (offsets 1..near, then far..w) at once. Written on contiguous slices with
    zero-based indices, so the update vectorises (no negative-index wrap-around checks,
    no reduction to reorder); exact order of operations, no fastmath."""
    cols, near, far = layout.values, layout.near, layout.far
    N = cols.shape[0]
    w = layout_width(layout)
    for j in range(N):
        x = v[j] / cols[j, 0]
        v[j] = x
        e = min(near, N - 1 - j)
        cj = cols[j, 1 : e + 1]
        below = v[j + 1 : j + 1 + e]
        for d in range(e):
            below[d] -= cj[d] * x
        e2 = min(w, N - 1 - j) - far + 1
        if e2 > 0:
            c2 = cols[j, near + 1 : near + 1 + e2]
            below2 = v[j + far : j + far + e2]
            for d in range(e2):
                below2[d] -= c2[d] * x


@jit
def band_solve_upper(layout, v):
    """In place: v <- L_A^{-T} v, from the backward row layout (:func:`rows_backward`):
    from the last row up, x_i is removed from the entries before it that its row keeps
    (columns i - w .. i - far, then i - near .. i - 1) at once (vectorised as
    :func:`band_solve_lower`)."""
    rowb, near, far = layout.values, layout.near, layout.far
    N, nk = rowb.shape
    w = layout_width(layout)
    a = w - far + 1
    for r in range(N):
        i = N - 1 - r
        x = v[i] / rowb[r, nk - 1]
        v[i] = x
        s1 = max(0, w - i)
        if s1 < a:
            r1 = rowb[r, s1:a]
            above1 = v[i - w + s1 : i - far + 1]
            for k in range(a - s1):
                above1[k] -= r1[k] * x
        s = max(0, near - i)
        ri = rowb[r, a + s : a + near]
        above = v[i - near + s : i]
        for k in range(near - s):
            above[k] -= ri[k] * x


@jit
def bordered_cholesky(band, border, C):
    """Factor H = [[A, B], [B^T, C]]: ``band`` holds A's lower band and ``border[:N]``
    holds B on entry; on return they hold L_A and W, and ``border[N:]`` holds L_S."""
    band_cholesky(band)
    border_cholesky(band, border, C)


@jit
def schur_complement(band, border, C):
    """W = L_A^{-1} B in place of B in ``border[:N]``, for a band already factored (``band``
    = L_A, with or without a gap), and the Schur complement C - W^T W, returned: the
    precision of the border's variables once the band's are integrated out."""
    N = band.shape[0]
    K = C.shape[0]
    cols = columns(band)
    col = np.empty(N)
    for k in range(K):
        for i in range(N):
            col[i] = border[i, k]
        band_solve_lower(cols, col)
        for i in range(N):
            border[i, k] = col[i]
    S = C.copy()
    for k in range(K):
        for l in range(K):
            s = 0.0
            for i in range(N):
                s += border[i, k] * border[i, l]
            S[k, l] -= s
    return S


@jit
def border_cholesky(band, border, C):
    """The border's part of :func:`bordered_cholesky` for a band already factored
    (``band`` = L_A, with or without a gap): W = L_A^{-1} B in ``border[:N]`` and L_S,
    the factor of C - W^T W, in ``border[N:]``."""
    N = band.shape[0]
    K = C.shape[0]
    S = schur_complement(band, border, C)
    for k in range(K):
        for l in range(k + 1):
            s = S[k, l]
            for j in range(l):
                s -= border[N + k, j] * border[N + l, j]
            if l < k:
                border[N + k, l] = s / border[N + l, l]
            else:
                if not s > 0.0:
                    raise ValueError("bordered_cholesky: matrix is not positive definite")
                border[N + k, k] = np.sqrt(s)
        for l in range(k + 1, K):
            border[N + k, l] = 0.0


@jit
def solve_lower(cols, border, v):
    """In place: v <- L^{-1} v for v = (v_path (N), v_params (K)); ``cols`` is L_A's
    column layout (:func:`columns`)."""
    N = cols.values.shape[0]
    K = border.shape[1]
    band_solve_lower(cols, v[:N])
    # v_params -= W^T v_path, one pass over W's rows (contiguous), each sum in row order.
    vp = v[N : N + K]
    for i in range(N):
        x = v[i]
        wi = border[i, :K]
        for k in range(K):
            vp[k] -= wi[k] * x
    for k in range(K):
        s = v[N + k]
        for j in range(k):
            s -= border[N + k, j] * v[N + j]
        v[N + k] = s / border[N + k, k]


@jit
def solve_upper(rowb, border, v):
    """In place: v <- L^{-T} v; ``rowb`` is L_A's backward row layout
    (:func:`rows_backward`)."""
    N = rowb.values.shape[0]
    K = border.shape[1]
    for k in range(K - 1, -1, -1):
        s = v[N + k]
        for j in range(k + 1, K):
            s -= border[N + j, k] * v[N + j]
        v[N + k] = s / border[N + k, k]
    for i in range(N):
        s = 0.0
        for k in range(K):
            s += border[i, k] * v[N + k]
        v[i] -= s
    band_solve_upper(rowb, v[:N])


@jit
def times_upper(layout, border, x, out):
    """out <- L^T x for the bordered factor L (``layout``: L_A's column layout,
    :func:`columns`): L^T = [[L_A^T, W], [0, L_S^T]], so the path's part is L_A^T x_path +
    W x_params, each entry a contiguous dot product down L_A's column (two with a gap),
    and the parameters' part L_S^T x_params. ``x`` and ``out`` must not share memory."""
    cols, near, far = layout.values, layout.near, layout.far
    N = cols.shape[0]
    w = layout_width(layout)
    K = border.shape[1]
    for j in range(N):
        e = min(near, N - 1 - j)
        cj = cols[j, : e + 1]
        xj = x[j : j + e + 1]
        s = 0.0
        for d in range(e + 1):
            s += cj[d] * xj[d]
        e2 = min(w, N - 1 - j) - far + 1
        if e2 > 0:
            c2 = cols[j, near + 1 : near + 1 + e2]
            x2 = x[j + far : j + far + e2]
            for d in range(e2):
                s += c2[d] * x2[d]
        wj = border[j, :K]
        for k in range(K):
            s += wj[k] * x[N + k]
        out[j] = s
    for k in range(K):
        s = 0.0
        for i in range(k, K):
            s += border[N + i, k] * x[N + i]
        out[N + k] = s
