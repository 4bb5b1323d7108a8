"""The parameters' Laplace move (``hmc_param_moves``): a random-walk step of the
parameters that carries the path along its conditional posterior, exactly.

For parameters p let xhat(p) be the path that damped Gauss-Newton reaches on A0(., p)
from r(p), the HMC mass matrix's Gaussian's mean of the path given p (its centre moved
along its regression on the parameters, :func:`linear_start`), and L(p) the Cholesky
factor of the Gauss-Newton Hessian of A0 in the path at (xhat(p), p)
(:func:`conditional_mode`; each iteration's Hessian and gradient in one pass over the
model's derivatives, :func:`path_gauss_newton`). Write the chain's path as
x = xhat(p) + L(p)^-T z. A move draws p' = p + s F xi (xi standard normal; F, the
proposal's factor, and s, its scale, adapted in the warm-up) and keeps z:
x' = xhat(p') + L(p')^-T z. Given the step, the map
(p, x) -> (p', x') is undone by the opposite step, which is as likely, and its Jacobian
determinant is det L(p) / det L(p'), so accepting with probability

    min(1, exp(A0(x, p) - A0(x', p')) det L(p) / det L(p'))

leaves exp(-A0) invariant, whatever xhat and L are, as long as they are functions of p
alone: hence a start that is a function of p and a deterministic iteration. A proposal
outside the parameters' bounds, or where the iteration fails, is rejected. Where the path's
conditional posterior is the Gaussian with mean xhat(p) and precision L L^T, the ratio is
that of the parameters' marginal posterior, so the parameters take random-walk steps on
their marginal, and the path follows each step through the model: the spike times of
the neuron model, which no fixed mass matrix's linear regression of the path on the
parameters carries (README: The neuron model).

The adaptation (the warm-up only; the recorded kernel is fixed): F is made once, at the
chain's first move, from the Laplace approximation of the parameters' marginal at the
path's conditional mode: F F^T = S^-1 with S = C - B^T A^-1 B, the Schur complement of
the full Gauss-Newton Hessian [[A, B], [B^T, C]] at (xhat(p), p) (:func:`laplace_factor`;
where S is not positive definite, the mass matrix's parameter block instead). The scale s
adapts by Robbins-Monro towards acceptance :data:`TARGET_ACCEPT` with a gain 1 / sqrt(t),
t counting the warm-up's moves, and the recording uses the iterates' weighted average
(:data:`AVERAGE_DECAY`), set at its first move. Measured on the neuron (2 chains of 500
warm-up + 1,500 recorded transitions, README: The Laplace moves): bulk ESS of the worst
parameter 43 and the median 130, R-hat at most 1.07, against 24, 49 and 1.09 with F
first the averaged mass matrix's (40 times too narrow there in g_Na) and then remade
from the warm-up draws' covariance, whose few effective draws make a poor estimate in 19
dimensions.
"""

import numpy as np

from depi.kernels.banded import (
    band_cholesky_checked,
    band_solve_lower,
    band_solve_upper,
    columns,
    rows_backward,
    schur_complement,
)

TEMPLATES = ("path_action", "path_gauss_newton", "linear_start", "conditional_mode", "laplace_moves", "adapt_proposal",
             "laplace_factor")

#: Random-walk Metropolis' optimal acceptance in many dimensions (Roberts, Gelman &
#: Gilks 1997), the scale's adaptation target.
TARGET_ACCEPT = 0.234
#: Damped Gauss-Newton: at most this many iterations, each a step halved up to
#: MAX_HALVINGS times until A0 decreases, stopping where the Newton decrement
#: g^T A^-1 g / 2 is below DECREMENT (in units of A0). Any xhat(p) keeps the move exact;
#: its accuracy only sets how well the map follows the path's conditional posterior. Where
#: that is Gaussian with mode x* and xhat = x* + e, e^T A e / 2 is the decrement d, and
#: e changes a move's log acceptance ratio by z^T L^T (e - e') to first order (z standard
#: normal), an sd of at most 2 sqrt(2 d): 0.09 at d = 1e-3, against the random walk's
#: own spread of order 1. Measured on the neuron (from the linear start): the decrement is
#: 3e3-3e4, then 26-600, then 1e-5-0.2, then below 2e-6 (1e-8, the earlier tolerance,
#: took one iteration more in most modes, 7 ms each there).
MAX_ITER = 50
MAX_HALVINGS = 30
DECREMENT = 1e-3
#: Runtime estimate (:func:`mode_seconds`): Gauss-Newton iterations per conditional mode
#: (3-5 measured on the neuron, from the linear start, at DECREMENT).
MODE_ITERATIONS = 4
#: ``tune``: log s, the moves of the warm-up so far, accepted and tried while recording,
#: whether F has been made, the weighted average of log s (:data:`AVERAGE_DECAY`), and
#: whether s has been set to it for the recording.
LOG_SCALE, MOVES, ACCEPTED, TRIED, READY, LOG_BAR, FINAL = range(7)
TUNE_SIZE = 7
#: The recorded scale is the warm-up's iterates' average with weights t^-kappa, kappa =
#: AVERAGE_DECAY (the averaged iterate of the HMC step's dual averaging, Hoffman & Gelman
#: 2014): log s_bar <- t^-kappa log s + (1 - t^-kappa) log s_bar. The last iterate itself
#: wanders: one NaKL chain recorded acceptance 0.40 at it, against the target 0.234.
AVERAGE_DECAY = 0.75


def mode_seconds(sites: int, D: int, leapfrog_seconds: float) -> float:
    """Runtime estimate of one conditional mode over ``sites`` path values of D components
    (a move makes one, and each transition one more at its start): MODE_ITERATIONS
    iterations, each about two leapfrog steps' worth of the model's derivatives and
    actions (``leapfrog_seconds``: the kernel's estimate of one step) plus a band Cholesky
    of about sites (2D)^2 multiply-adds at 1 ns each. On the neuron (20,004 values, D = 4)
    that is 18 ms against 17-25 ms measured."""
    return MODE_ITERATIONS * (2.0 * leapfrog_seconds + sites * (2 * D) ** 2 * 1e-9)


def path_action(path, params, target, Fc, g):
    """A0 at (path, params) (fills the work arrays ``Fc``, ``g``)."""
    fill_cache(path, params, target.u, target.reads, target.hdt, Fc, g)  # noqa: F821  (a template)
    return measurement_total(path, target.y, target.mask, target.Rm, target.kind) + model_total(g, target.Rf, target.wf)  # noqa: F821


def path_gauss_newton(path, params, target, band, g, gpath):
    """The path's block of the Gauss-Newton Hessian of A0 at (path, params) into ``band``
    (:func:`depi.kernels.hmc.gauss_newton`'s band, the same sums in the same order, without
    the parameters' border), and A0's gradient in the path into ``gpath`` (the sums of
    :func:`depi.kernels.action.gradient_into`, in its order), from the model residuals
    ``g`` at the path (:func:`path_action`'s): each row's derivatives of F evaluated once,
    for both, where the two builds evaluate them three times."""
    reads, Rf, hdt, u, wf, order = target.reads, target.Rf, target.hdt, target.u, target.wf, target.order
    m1, D = path.shape
    R = reads.shape[1]
    K = params.shape[0]
    w = band.shape[1] - 1
    band[:, :] = 0.0
    measurement_gradient(path, target, gpath)  # noqa: F821  (a template)
    here = np.empty((D, R))
    ahead = np.empty((D, R))
    dp = np.empty(K)
    cols = np.empty(2 * (R + 1), np.int64)
    vals = np.empty(2 * (R + 1))
    for b in range(D):
        component_grad(path[0], params, u[0], b, reads, here[b], dp)  # noqa: F821  (bound per model)
    for n in range(m1):
        if n < m1 - 1:
            for b in range(D):
                component_grad(path[n + 1], params, u[n + 1], b, reads, ahead[b], dp)  # noqa: F821
        for b in range(D):
            model_gradient_row(n, b, g, Rf, wf, hdt, here[b], reads, gpath)  # noqa: F821  (a template)
        if n == m1 - 1:
            break
        for b in range(D):
            rfb = Rf * wf[b]
            nnz = jacobian_row(n, b, here[b], ahead[b], reads, hdt, order, cols, vals)  # noqa: F821
            for i in range(nnz):
                for j in range(nnz):
                    d = cols[i] - cols[j]
                    if 0 <= d <= w:
                        band[cols[i], d] += rfb * vals[i] * vals[j]
        here[:, :] = ahead
    measurement_curvature(path, target, band)  # noqa: F821


def linear_start(params, centre, border, rowb, order, ref, v):
    """The mass matrix's Gaussian's mean of the path given ``params`` into ``ref``:
    c_x - A^-1 B (params - c_p), for the mass matrix H = [[A, B], [B^T, C]] (its factor's
    band layout ``rowb``, :func:`depi.kernels.banded.rows_backward`, and ``border``) and
    its centre c (band order); A^-1 B = L_A^-T W. A function of ``params`` alone."""
    m1, D = ref.shape
    K = params.shape[0]
    N = m1 * D
    for i in range(N):
        s = 0.0
        for k in range(K):
            s += border[i, k] * (params[k] - centre[N + k])
        v[i] = s
    band_solve_upper(rowb, v)
    for n in range(m1):
        for b in range(D):
            i = n * D + order[b]
            ref[n, b] = centre[i] - v[i]


def conditional_mode(ref, params, target, x, band, work):
    """Damped Gauss-Newton on A0(., params) from ``ref`` into ``x``; on return ``band``
    holds the factor L of the path's Gauss-Newton Hessian at (x, params). Returns (ok,
    log det L, A0 at x); ok is False where a Hessian is not positive definite or A0 is not
    finite. ``work``: (Fc, g, gpath, trial, v) as :func:`laplace_moves` makes them."""
    Fc, g, gpath, trial, v = work
    m1, D = x.shape
    order = target.order
    x[:, :] = ref
    a = path_action(x, params, target, Fc, g)
    if not np.isfinite(a):
        return False, 0.0, a
    for it in range(MAX_ITER + 1):
        # (g holds the residuals at x: the last path_action was at x)
        path_gauss_newton(x, params, target, band, g, gpath)
        if not band_cholesky_checked(band):
            return False, 0.0, a
        if it == MAX_ITER:
            break
        for n in range(m1):
            for b in range(D):
                v[n * D + order[b]] = gpath[n, b]
        band_solve_lower(columns(band), v)
        decrement = 0.0
        for i in range(v.shape[0]):
            decrement += v[i] * v[i]
        if 0.5 * decrement < DECREMENT:
            break
        band_solve_upper(rows_backward(band), v)
        t = 1.0
        accepted = False
        for _ in range(MAX_HALVINGS):
            for n in range(m1):
                for b in range(D):
                    trial[n, b] = x[n, b] - t * v[n * D + order[b]]
            a_new = path_action(trial, params, target, Fc, g)
            if a_new < a:
                accepted = True
                break
            t *= 0.5
        if not accepted:
            break
        x[:, :] = trial
        a = a_new
    logdet = 0.0
    for i in range(band.shape[0]):
        logdet += np.log(band[i, 0])
    return True, logdet, a


def laplace_moves(path, params, state, target, n_moves, adapt, recording, rng, w):
    """``n_moves`` Laplace moves of (path, params), in place (the module's docstring; ``w``:
    the band's lower bandwidth, :attr:`depi.problem.Problem.band`);
    with ``adapt``, the proposal's scale adapts (``state.move_tune``; ``move_factor`` is
    made at the first move); with ``recording``, the acceptance is counted."""
    m1, D = path.shape
    K = params.shape[0]
    N = m1 * D
    order = target.order
    tune, F = state.move_tune, state.move_factor
    w1 = w + 1
    if not adapt and tune[FINAL] == 0.0 and tune[MOVES] > 0.0:
        # the recording's fixed scale: the warm-up's averaged iterate
        tune[LOG_SCALE] = tune[LOG_BAR]
        tune[FINAL] = 1.0
    ref, scratch = np.empty((m1, D)), np.empty(N)
    rowb = rows_backward(state.band)
    linear_start(params, state.centre, state.border, rowb, order, ref, scratch)
    work = (np.empty((m1, D)), np.empty((m1 - 1, D)), np.empty((m1, D)), np.empty((m1, D)), np.empty(N))
    Fc, g = work[0], work[1]
    xh, L = np.empty((m1, D)), np.empty((N, w1))
    xh1, L1 = np.empty((m1, D)), np.empty((N, w1))
    ok, logdet, _ = conditional_mode(ref, params, target, xh, L, work)
    if not ok:
        return
    if tune[READY] == 0.0:
        laplace_factor(xh, params, state, target, L, F)
        tune[LOG_SCALE] = np.log(2.38 / np.sqrt(K))
        tune[READY] = 1.0
    # z = L^T (x - xhat) in the band's order
    d = np.empty(N)
    for n in range(m1):
        for b in range(D):
            d[n * D + order[b]] = path[n, b] - xh[n, b]
    z = np.empty(N)
    for j in range(N):
        s = 0.0
        for i in range(j, min(N, j + w1)):
            s += L[i, i - j] * d[i]
        z[j] = s
    a_cur = path_action(path, params, target, Fc, g)
    p1 = np.empty(K)
    x1 = np.empty((m1, D))
    xi = np.empty(K)
    for _ in range(n_moves):
        for k in range(K):
            xi[k] = rng.standard_normal()
        log_u = np.log(rng.random())
        scale = np.exp(tune[LOG_SCALE])
        inside = True
        for k in range(K):
            s = 0.0
            for l in range(K):
                s += F[k, l] * xi[l]
            p1[k] = params[k] + scale * s
            if not (target.lo[k] <= p1[k] <= target.hi[k]):
                inside = False
        alpha = 0.0
        accepted = False
        if inside:
            linear_start(p1, state.centre, state.border, rowb, order, ref, scratch)
            ok, logdet1, _ = conditional_mode(ref, p1, target, xh1, L1, work)
            if ok:
                v = z.copy()
                band_solve_upper(rows_backward(L1), v)
                for n in range(m1):
                    for b in range(D):
                        x1[n, b] = xh1[n, b] + v[n * D + order[b]]
                a_new = path_action(x1, p1, target, Fc, g)
                log_alpha = a_cur - a_new + logdet - logdet1
                if np.isfinite(log_alpha):
                    alpha = 1.0 if log_alpha >= 0.0 else np.exp(log_alpha)
                    if log_u < log_alpha:
                        accepted = True
                        path[:, :] = x1
                        params[:] = p1
                        xh[:, :] = xh1
                        L[:, :] = L1
                        logdet = logdet1
                        a_cur = a_new
        if recording:
            tune[TRIED] += 1.0
            tune[ACCEPTED] += 1.0 if accepted else 0.0
        if adapt:
            adapt_proposal(state, alpha)


def adapt_proposal(state, alpha):
    """One warm-up move's adaptation of the scale (the module's docstring), in place."""
    tune = state.move_tune
    tune[MOVES] += 1.0
    tune[LOG_SCALE] += (alpha - TARGET_ACCEPT) / np.sqrt(tune[MOVES])
    eta = tune[MOVES] ** -AVERAGE_DECAY
    tune[LOG_BAR] = eta * tune[LOG_SCALE] + (1.0 - eta) * tune[LOG_BAR]


def laplace_factor(xh, params, state, target, L, F):
    """F, with F F^T the inverse of the parameters' Laplace marginal precision S = C - W^T W
    at (xh, params) (W = L^-1 B; ``L``: the path's factor there, :func:`conditional_mode`;
    B, C: the full Gauss-Newton Hessian's border, :func:`depi.kernels.hmc.gauss_newton`),
    as V diag(lambda)^-1/2 from S's eigenvectors; where S is not positive definite, the
    inverse transpose of the mass matrix's factor of its parameter block (``state.border``)."""
    N, w1 = L.shape
    K = params.shape[0]
    band, B, C = np.empty((N, w1)), np.empty((N + K, K)), np.empty((K, K))
    gauss_newton(xh, params, target, 0.0, band, B, C)  # noqa: F821  (a template)
    S = schur_complement(L, B, C)
    lam, V = np.linalg.eigh(0.5 * (S + S.T))
    if lam.min() > 0.0:
        for k in range(K):
            for l in range(K):
                F[k, l] = V[k, l] / np.sqrt(lam[l])
        return
    LS = np.zeros((K, K))
    for k in range(K):
        for l in range(k + 1):
            LS[k, l] = state.border[N + k, l]
    F[:, :] = np.linalg.inv(LS).T
