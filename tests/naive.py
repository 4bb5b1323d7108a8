"""Slow, obviously-correct NumPy references for the fast kernels.

Written independently of ``depi.kernels``: the vector fields with ``np.roll``, the action
as one vectorised sum, a Metropolis sweep that recomputes the whole action for every
move, and the exact Gaussian posterior of a linear model.
"""

import numpy as np


def lorenz96_F(x, p):
    """dx_a/dt = x_{a-1}(x_{a+1} - x_{a-2}) - x_a + f over the last axis."""
    return np.roll(x, 1, -1) * (np.roll(x, -1, -1) - np.roll(x, 2, -1)) - x + p[0]


def linear_F(x, p):
    """dx_b/dt = -x_b + 0.6 x_{b+1} - 0.3 x_{b-1} + p."""
    return -x + 0.6 * np.roll(x, -1, -1) - 0.3 * np.roll(x, 1, -1) + p[0]


VECTOR_FIELDS = {"lorenz96": lorenz96_F, "linear": linear_F}


def g_all(F, path, p, dt):
    Fx = F(path, p)
    return path[1:] - path[:-1] - 0.5 * dt * (Fx[1:] + Fx[:-1])


def action(F, path, p, y, mask, Rm, Rf, dt, measurement="gaussian", beta=1.0):
    """A0 = measurement term over mask + (beta / 2) sum_n sum_b Rf_b g_b(n)^2; Rm and Rf
    are numbers or (D,) per-component weights."""
    r = (y - path)[mask]
    rm = np.broadcast_to(np.asarray(Rm, float), path.shape)[mask]
    if measurement == "gaussian":
        meas = 0.5 * np.sum(rm * r**2)
    else:
        meas = 4.0 * np.sum(np.log(1.0 + 0.5 * rm * r**2))
    return meas + 0.5 * beta * np.sum(np.asarray(Rf, float) * g_all(F, path, p, dt) ** 2)


def beta_at(s, beta0, anneal):
    return 1.0 if s >= anneal - 1 else beta0 ** (1.0 - s / (anneal - 1.0))


def replay_sweeps(F, problem, settings, state, n_sweeps):
    """Replay ``n_sweeps`` sweeps from ``state`` with the kernel's order of RNG draws,
    deciding every move from full-action differences. Returns (path, params, the path
    and params after every recorded sweep)."""
    y = np.where(problem.obs.mask, problem.obs.y, 0.0)
    mask = problem.obs.mask
    path, params = state.path.copy(), state.params.copy()
    ms = state.kernels["metropolis"]
    step_path, step_params = ms.step_path.copy(), ms.step_params.copy()
    acc_path, acc_params = ms.accepted_path.copy(), ms.accepted_params.copy()
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = state.rng_state
    burnin = settings.anneal_sweeps + settings.settle_sweeps
    recorded = []

    def A(x, p, beta):
        return action(F, x, p, y, mask, problem.Rm_array, problem.Rf_array, problem.dt, problem.measurement, beta)

    for s in range(state.sweep, state.sweep + n_sweeps):
        beta = beta_at(s, settings.beta0, settings.anneal_sweeps)
        for n in range(problem.m + 1):
            for a in range(problem.D):
                x_new = path[n, a] + step_path[n, a] * rng.standard_normal()
                trial = path.copy()
                trial[n, a] = x_new
                dA = A(trial, params, beta) - A(path, params, beta)
                if dA <= 0.0 or rng.random() < np.exp(-dA):
                    path = trial
                    acc_path[n, a] += 1
        for k in range(problem.K):
            p_new = params[k] + step_params[k] * rng.standard_normal()
            if not problem.lo[k] <= p_new <= problem.hi[k]:
                continue
            trial = params.copy()
            trial[k] = p_new
            dA = A(path, trial, beta) - A(path, params, beta)
            if dA <= 0.0 or rng.random() < np.exp(-dA):
                params = trial
                acc_params[k] += 1
        if s < burnin:
            if (s + 1) % settings.adapt_every == 0:
                gain, target = settings.adapt_gain, settings.target_accept
                step_path *= np.exp(gain * (acc_path / settings.adapt_every - target))
                step_params *= np.exp(gain * (acc_params / settings.adapt_every - target))
                step_params = np.minimum(step_params, problem.hi - problem.lo)
                acc_path[:] = 0
                acc_params[:] = 0
        else:
            recorded.append(np.concatenate([path.ravel(), params]))
    return path, params, np.array(recorded).reshape(len(recorded), -1)


def gaussian_posterior(problem, beta=1.0):
    """Exact mean and covariance of exp(-A0) over z = (path.ravel(), params) for a model
    whose g is affine in z and a Gaussian measurement term (the ``linear`` model)."""
    F = VECTOR_FIELDS[problem.model.name]
    m1, D, K = problem.m + 1, problem.D, problem.K
    mask = problem.obs.mask
    y = np.where(mask, problem.obs.y, 0.0)

    def residual(z):
        path, p = z[: m1 * D].reshape(m1, D), z[m1 * D :]
        meas = np.sqrt(np.broadcast_to(problem.Rm_array, path.shape)[mask]) * (path - y)[mask]
        model = (np.sqrt(beta * problem.Rf_array) * g_all(F, path, p, problem.dt)).ravel()
        return np.concatenate([meas, model])

    size = m1 * D + K
    r0 = residual(np.zeros(size))
    J = np.stack([residual(e) - r0 for e in np.eye(size)], axis=1)
    H = J.T @ J
    cov = np.linalg.inv(H)
    mean = -cov @ (J.T @ r0)
    return mean, cov


def dense_from_factor(band, border):
    """The dense lower-triangular L of a bordered band factor (depi.kernels.banded's
    storage: ``band[i, j] = L_A[i, i - j]``, W and L_S in ``border``)."""
    N, w1 = band.shape
    K = border.shape[1]
    L = np.zeros((N + K, N + K))
    for i in range(N):
        for j in range(min(w1 - 1, i) + 1):
            L[i, i - j] = band[i, j]
    L[N:, :N] = border[:N].T
    L[N:, N:] = border[N:]
    return L
