"""Relaxation of A0: from a path and parameters downhill to a minimum of the action.

Two methods, both on depi's Numba action gradient:
``flow`` integrates the gradient flow dX/ds = -dA0/dX itself with scipy's adaptive BDF
method (the flow is stiff: explicit steps are held to 2 / (largest Hessian eigenvalue),
and the Hessian sparsity from the model's ``reads`` makes its finite-difference
Jacobian cheap), until |dA0/dX| < gtol; ``lbfgs`` is scipy's bounded quasi-Newton
minimiser, faster, and from a given start it can end in another minimum than the flow
does; ``gn`` is damped Gauss-Newton (Levenberg-Marquardt) on the banded Gauss-Newton
Hessian (:mod:`depi.gauss_newton`), for stiff models with weights of very different
sizes (the neuron model), where the gradient methods crawl. Parameters stay within
their bounds (the uniform prior's support): the flow's parameter velocity is zeroed at
a bound it pushes against, the other methods project onto the bounds.

Used by the landscape experiment (:mod:`depi.landscape`), the seeding of chains and the
HMC/MALA preconditioner (:mod:`depi.burnin`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from depi.gauss_newton import gauss_newton_factor, solve, to_band
from depi.problem import Problem

__all__ = ["METHODS", "Relaxation", "hessian_sparsity", "relax"]

METHODS = ("flow", "lbfgs", "gn")


@dataclass(frozen=True)
class Relaxation:
    path: np.ndarray  # (m+1, D) X_final
    params: np.ndarray  # (K,)
    action: float  # A0(X_final)
    gradient_norm: float
    evaluations: int  # gradient evaluations
    seconds: float


def hessian_sparsity(problem: Problem):
    """``scipy.sparse`` pattern of d2A0/dz2 over z = (path.ravel(), params): the values
    in one residual g_b(n) (x_b and the components F_b reads, at n and n+1, and the
    parameters) interact; the measurement term is diagonal."""
    from scipy.sparse import coo_matrix

    m1, D, K = problem.m + 1, problem.D, problem.K
    rows, cols = [], []
    for b in range(D):
        comps = np.unique(np.concatenate([[b], problem.reads[b]]))
        for n in range(m1 - 1):
            v = np.concatenate([n * D + comps, (n + 1) * D + comps, m1 * D + np.arange(K)])
            rows.append(np.repeat(v, v.size))
            cols.append(np.tile(v, v.size))
    size = m1 * D + K
    rows.append(np.arange(size))
    cols.append(np.arange(size))
    r, c = np.concatenate(rows), np.concatenate(cols)
    pattern = coo_matrix((np.ones(r.size), (r, c)), shape=(size, size)).tocsr()
    pattern.data[:] = 1.0
    return pattern


def _projected_gradient(problem: Problem, z: np.ndarray, beta: float = 1.0) -> tuple[float, np.ndarray]:
    n = (problem.m + 1) * problem.D
    params = np.clip(z[n:], problem.lo, problem.hi)
    a0, gp, gk = problem.gradient(z[:n].reshape(problem.m + 1, problem.D), params, beta)
    held = ((params <= problem.lo) & (gk > 0)) | ((params >= problem.hi) & (gk < 0))
    gk[held] = 0.0
    return a0, np.concatenate([gp.ravel(), gk])


def relax(problem: Problem, path, params, method: str = "flow", gtol: float = 1e-3, rtol: float = 1e-5,
          max_evals: int = 200_000, beta: float = 1.0) -> Relaxation:  # fmt: skip
    """Relax A0 (with Rf -> beta Rf) from (path, params) until the gradient's 2-norm
    is below ``gtol``.

    ``flow``: the gradient flow by BDF with relative tolerance ``rtol``; ``lbfgs``:
    L-BFGS-B; ``gn``: damped Gauss-Newton, which also stops when a step lowers A0 by less
    than ``rtol`` * 1e-3 relative (the minimum to working precision: the gradient norm of
    a stiff action can stay above any fixed gtol). ``beta`` is for lbfgs and gn. Raises
    if ``max_evals`` gradient evaluations do not get there (lbfgs, flow).
    """
    path = problem.check_path(path).copy()
    params = problem.check_params(params).copy()
    if not (gtol > 0 and rtol > 0 and max_evals >= 1):
        raise ValueError(f"gtol, rtol, max_evals: must be positive, got {gtol}, {rtol}, {max_evals}")
    t0 = time.perf_counter()
    if method == "flow" and beta != 1.0:
        raise ValueError(f"beta: the flow relaxes A0 at beta = 1 only, got {beta}")
    if method == "flow":
        action, gnorm, evals = _flow(problem, path, params, gtol, rtol, max_evals)
    elif method == "lbfgs":
        action, gnorm, evals = _lbfgs(problem, path, params, gtol, max_evals, beta)
    elif method == "gn":
        action, gnorm, evals = _gauss_newton(problem, path, params, gtol, 1e-3 * rtol, max_evals, beta)
    else:
        raise ValueError(f"method: must be one of {list(METHODS)}, got {method!r}")
    return Relaxation(path, params, action, gnorm, evals, time.perf_counter() - t0)


def _flow(problem: Problem, path, params, gtol, rtol, max_evals):
    from scipy.integrate import solve_ivp

    n = path.size
    evals = 0

    def velocity(s, z):
        nonlocal evals
        evals += 1
        if evals > max_evals:
            raise RuntimeError(f"relax: no convergence within max_evals = {max_evals} gradient evaluations")
        return -_projected_gradient(problem, z)[1]

    def converged(s, z):
        return np.linalg.norm(velocity(s, z)) - gtol

    converged.terminal = True
    z0 = np.concatenate([path.ravel(), params])
    sol = solve_ivp(velocity, (0.0, 1e12), z0, method="BDF", jac_sparsity=hessian_sparsity(problem),
                    events=converged, rtol=rtol, atol=rtol * 1e-2)  # fmt: skip
    if sol.status != 1:
        raise RuntimeError(f"relax: the flow integration stopped without converging: {sol.message}")
    z = sol.y[:, -1]
    path[...] = z[:n].reshape(path.shape)
    params[...] = np.clip(z[n:], problem.lo, problem.hi)
    a0, g = _projected_gradient(problem, np.concatenate([path.ravel(), params]))
    return float(a0), float(np.linalg.norm(g)), evals


def _lbfgs(problem: Problem, path, params, gtol, max_evals, beta=1.0):
    from scipy.optimize import minimize

    shape, n = path.shape, path.size

    def fun(z):
        return _projected_gradient(problem, z, beta)

    bounds = [(None, None)] * n + list(zip(problem.lo, problem.hi))
    res = minimize(fun, np.concatenate([path.ravel(), params]), jac=True, method="L-BFGS-B", bounds=bounds,
                   options={"maxiter": max_evals, "maxfun": max_evals, "gtol": gtol / np.sqrt(n + params.size),
                            "ftol": 1e-15, "maxcor": 20})  # fmt: skip
    path[...] = res.x[:n].reshape(shape)
    params[...] = np.clip(res.x[n:], problem.lo, problem.hi)
    a0, g = _projected_gradient(problem, np.concatenate([path.ravel(), params]), beta)
    return float(a0), float(np.linalg.norm(g)), int(res.nfev)


def _gauss_newton(problem: Problem, path, params, gtol, ftol, max_evals, beta=1.0):
    """Levenberg-Marquardt: the step (H_GN + lam I)^-1 grad, with parameters at a bound
    they are pushed against held there, and the step halved (projected onto the bounds)
    until A0 decreases; lam shrinks after a full step and grows after a shortened one.
    Stops at |grad| < gtol, at a relative decrease below ``ftol``, or when no step
    lowers A0."""
    n = path.size
    idx = to_band(problem)
    a0, gp, gk = problem.gradient(path, params, beta)
    lam, evals = 1e-6, 1

    def projected(gp, gk):
        g = np.concatenate([gp.ravel(), gk])
        held = ((params <= problem.lo) & (gk > 0)) | ((params >= problem.hi) & (gk < 0))
        g[n:][held] = 0.0
        return g, held

    while evals < max_evals:
        g, held = projected(gp, gk)
        if np.linalg.norm(g) < gtol:
            break
        band, border = gauss_newton_factor(problem, path, params, ridge=lam, beta=beta)
        step = solve(band, border, g, idx)
        step[n:][held] = 0.0
        alpha, accepted = 1.0, False
        while alpha > 1e-6 and evals < max_evals:
            new_path = path - alpha * step[:n].reshape(path.shape)
            new_params = np.clip(params - alpha * step[n:], problem.lo, problem.hi)
            a1, gp1, gk1 = problem.gradient(new_path, new_params, beta)
            evals += 1
            if np.isfinite(a1) and a1 < a0:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            lam *= 100.0
            if lam > 1e12:
                break
            continue
        decrease = a0 - a1
        path[...], params[...], a0, gp, gk = new_path, new_params, a1, gp1, gk1
        lam = max(lam / 4.0, 1e-12) if alpha == 1.0 else min(lam * 4.0, 1e12)
        if decrease <= ftol * max(1.0, abs(a0)):
            break
    g, _ = projected(gp, gk)
    return float(a0), float(np.linalg.norm(g)), evals
