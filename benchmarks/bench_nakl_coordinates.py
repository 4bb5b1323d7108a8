"""A prototype, not the engine: HMC on the neuron's posterior (config/nakl.yaml) in
model-error coordinates, to measure whether they mix where the state coordinates do not
(README: The neuron model).

The coordinates are z = (x(0), p, eps) with eps(n) = sqrt(Rf wf) g(n), n = 0 .. m - 1:
the path is the trapezoidal rule solved forward from x(0) with the residuals g(n)
(:func:`depi.kernels.tail.tail_solve`, as the unobserved tail of the prediction window
is sampled), so

    -log p(z) = A_meas(X(z)) + |eps|^2 / 2 + sum_{n >= 1} log |det(I - hdt dF/dx)(x(n))|

(the last term is the Jacobian of the map, :mod:`depi.kernels.tail`). The gradient is the
adjoint of the forward solve; the per-row derivatives of F and of the log-determinant
come from JAX (``jax.vmap`` over the rows), the backward recursion from Numba. The mass
matrix is the Gauss-Newton Hessian H of A0 at a reference state (the chain's start),
pushed forward by the fixed linear map T = dz/d(X, p) there: the momentum r ~ N(0, H)
lives in the state coordinates' cotangent space, and a leapfrog step is r -= (h/2) T^T
dU/dz, z += h T H^-1 r, with kinetic energy r^T H^-1 r / 2 (standard HMC with the
mass matrix T^-T H T^-1). The step is adapted by dual averaging in the warm-up, then
fixed; the trajectory is ``--trajectory`` / step leapfrog steps
(:func:`depi.kernels.hmc.leapfrog_steps`), at most ``--max-leapfrog``.

    python benchmarks/bench_nakl_coordinates.py --check        # the gradient against finite differences
    python benchmarks/bench_nakl_coordinates.py [--m 5000] [--state state.npz]
        [--warmup 60] [--record 300] [--seed 1]

``--state``: an .npz with the start's ``path`` and ``params`` (e.g. the last state of a
chain of depi's default kernel), and with ``--metric-from-state`` that chain's mass
matrix factor (``band``, ``border``); without it, the start is the minimum relaxed from
the truth by damped Gauss-Newton. The last line is one JSON
object: bulk ESS of x(0) and of every parameter, their posterior sds, the step,
acceptance and seconds.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_ess as be  # noqa: E402

from depi import config  # noqa: E402
from depi.experiment import make_problem, twin_data  # noqa: E402
from depi.gauss_newton import gauss_newton_factor, solve, to_band  # noqa: E402
from depi.guard import overlaid  # noqa: E402
from depi.kernels.common import Schedule  # noqa: E402
from depi.kernels.hmc import hmc_adapt, leapfrog_steps  # noqa: E402


@numba.njit(cache=True)
def adjoint(J, Fp, ldx, ldp, ell, hdt):
    """(dU/dx(0), lam, dU/dp): lam[n] = dU/dw(n - 1) for the forward solve's residuals w,
    from the rows' dF/dx ``J``, dF/dp ``Fp``, the log-determinant's derivatives ``ldx``,
    ``ldp`` and the measurement term's ``ell`` = dA_meas/dx(n)."""
    m1, D = ell.shape
    K = Fp.shape[2]
    lam = np.zeros((m1, D))
    gp = np.zeros(K)
    eye = np.eye(D)
    a = ell[m1 - 1] + ldx[m1 - 1]
    for n in range(m1 - 1, 0, -1):
        lam[n] = np.linalg.solve((eye - hdt * J[n]).T, a)
        for k in range(K):
            s = 0.0
            for b in range(D):
                s += lam[n, b] * (Fp[n, b, k] + Fp[n - 1, b, k])
            gp[k] += hdt * s + ldp[n, k]
        a = ell[n - 1] + (eye + hdt * J[n - 1]).T @ lam[n]
        if n - 1 >= 1:
            a = a + ldx[n - 1]
    return a, lam, gp


class ModelErrorPosterior:
    """U(z) and its gradient for z = (x0, p, eps) on ``problem`` (a depi Problem)."""

    def __init__(self, problem):
        import jax
        import jax.numpy as jnp

        jax.config.update("jax_enable_x64", True)
        t = problem.target
        self.problem, self.t, self.m, self.D, self.K = problem, t, problem.m, problem.D, problem.K
        self.hdt = float(t.hdt)
        self.sw = np.sqrt(float(t.Rf) * np.asarray(t.wf))
        self.Rm, self.mask, self.y = np.asarray(t.Rm), np.asarray(problem.obs.mask), np.nan_to_num(problem.y0)
        self.u, self.lo, self.hi = np.asarray(t.u), problem.lo, problem.hi
        self.kern = problem.model.kernels
        self.ws = self.kern.tail_workspace(self.D, t.reads.shape[1], self.K)
        F, D, hdt = be.jax_vector_field(problem.model.name), self.D, self.hdt

        def logdet(x, p, u):
            return jnp.linalg.slogdet(jnp.eye(D) - hdt * jax.jacfwd(F, argnums=0)(x, p, u))[1]

        def row(x, p, u):
            return (jax.jacfwd(F, argnums=0)(x, p, u), jax.jacfwd(F, argnums=1)(x, p, u),
                    jax.grad(logdet, argnums=(0, 1))(x, p, u))  # fmt: skip

        self.rows = jax.jit(jax.vmap(row, in_axes=(0, None, 0)))

    def row_derivatives(self, X, p):
        """(J, Fp, ldx, ldp) at every row of the path X."""
        J, Fp, (ldx, ldp) = self.rows(X, p, self.u)
        return np.asarray(J), np.asarray(Fp), np.asarray(ldx), np.asarray(ldp)

    def path(self, x0, p, eps):
        """(X, L): the path solved forward from x0 with residuals eps / sw, and its log-determinant."""
        X = np.zeros((self.m + 1, self.D))
        X[0] = x0
        L = self.kern.tail_solve(X, p, self.t, 0, eps / self.sw, self.ws)
        return X, L

    def to_z(self, X, p):
        """(x0, p, eps) of a path and parameters."""
        w = np.zeros((self.m, self.D))
        self.kern.tail_residuals(X, p, self.t, 0, w)
        return X[0].copy(), np.asarray(p, dtype=float).copy(), w * self.sw

    def value_and_grad(self, x0, p, eps, grad=True):
        """(U, (dU/dx0, dU/dp, dU/deps)); U = inf (no gradient) outside the bounds or if the solve fails."""
        if np.any(p <= self.lo) or np.any(p >= self.hi):
            return np.inf, None
        X, L = self.path(x0, p, eps)
        if not np.isfinite(L):
            return np.inf, None
        r = np.where(self.mask, X - self.y, 0.0)
        U = 0.5 * np.sum(self.Rm * r * r) + 0.5 * np.sum(eps * eps) + L
        if not grad:
            return U, None
        gx0, lam, gp = adjoint(*self.row_derivatives(X, p), self.Rm * r, self.hdt)
        return U, (gx0, gp, eps + lam[1:] / self.sw)


class PushedForwardMetric:
    """The Gauss-Newton mass matrix of the state coordinates at (Xr, pr), in z: T^-T H T^-1,
    T at (Xr, pr); ``factor``: H's (band, border) factor instead (e.g. a chain's mass
    matrix averaged over its warm-up states)."""

    def __init__(self, post: ModelErrorPosterior, Xr, pr, factor=None):
        problem = post.problem
        self.band, self.border = gauss_newton_factor(problem, Xr, pr) if factor is None else factor
        self.idx, self.N, self.m, self.D, self.K = to_band(problem), (problem.m + 1) * problem.D, post.m, post.D, post.K
        J, Fp, _, _ = post.row_derivatives(Xr, pr)
        eye = np.eye(post.D)
        self.M, self.P = eye - post.hdt * J, eye + post.hdt * J
        self.Fs = post.hdt * (Fp[:-1] + Fp[1:])
        self.sw = post.sw

    def T(self, vx, vp):
        """A tangent (dX, dp) -> (dx0, dp, deps)."""
        e = (np.einsum("nij,nj->ni", self.M[1:], vx[1:]) - np.einsum("nij,nj->ni", self.P[:-1], vx[:-1])
             - np.einsum("nik,k->ni", self.Fs, vp))  # fmt: skip
        return vx[0].copy(), vp.copy(), self.sw * e

    def Tt(self, cx0, cp, ce):
        """A covector (on x0, p, eps) -> (on X, p)."""
        s = self.sw * ce
        ox = np.zeros((self.m + 1, self.D))
        ox[0] += cx0
        ox[1:] += np.einsum("nij,ni->nj", self.M[1:], s)
        ox[:-1] -= np.einsum("nij,ni->nj", self.P[:-1], s)
        return ox, cp - np.einsum("nik,ni->k", self.Fs, s)

    def Hinv(self, rx, rp):
        v = solve(self.band, self.border, np.concatenate([rx.ravel(), rp]), self.idx)
        return v[: self.N].reshape(self.m + 1, self.D), v[self.N :]

    def draw(self, rng):
        """r ~ N(0, H): L xi in the band's order (L = [[L_A, 0], [W^T, L_S]])."""
        xi = rng.standard_normal(self.N + self.K)
        a, out = xi[: self.N], np.zeros(self.N + self.K)
        for j in range(self.band.shape[1]):
            out[j : self.N] += self.band[j:, j] * a[: self.N - j]
        out[self.N :] = self.border[: self.N].T @ a + self.border[self.N :] @ xi[self.N :]
        r = out[self.idx]
        return r[: self.N].reshape(self.m + 1, self.D), r[self.N :]


def sample(post, metric, start, warmup, record, seed, trajectory, max_leapfrog, target=0.8):
    """HMC in z from ``start`` = (x0, p, eps): the engine's dual averaging of the step
    (:func:`depi.kernels.hmc.hmc_adapt`, from 0.1) in the warm-up, then fixed at its
    averaged step. Returns (draws of (x0, p) : (record, D + K), acceptances, leapfrog
    steps per transition, the final step, seconds)."""
    x0, p, e = start
    U, G = post.value_and_grad(x0, p, e)
    rng = np.random.default_rng(seed)
    adapt = SimpleNamespace(step=np.array([0.1]), dual=np.zeros(4))
    sched = Schedule(0, 1.0, 0, True, 1, 1.0, target, True)
    draws, accs, nls = [], [], []
    t0 = time.time()
    for it in range(warmup + record):
        step = float(adapt.step[0])
        rx, rp = metric.draw(rng)
        vx, vp = metric.Hinv(rx, rp)
        H0 = U + 0.5 * (np.sum(rx * vx) + rp @ vp)
        h = step * (1 + 0.2 * (2 * rng.random() - 1))
        nl = min(max_leapfrog, leapfrog_steps(0, trajectory, step))
        zx0, zp, ze, Un, Gn = x0.copy(), p.copy(), e.copy(), U, G
        gx, gp = metric.Tt(*Gn)
        rx, rp = rx - 0.5 * h * gx, rp - 0.5 * h * gp
        ok = True
        for leap in range(nl):
            dx0, dp, de = metric.T(*metric.Hinv(rx, rp))
            zx0, zp, ze = zx0 + h * dx0, zp + h * dp, ze + h * de
            Un, Gn = post.value_and_grad(zx0, zp, ze)
            if not np.isfinite(Un) or Un - H0 > 1000:
                ok = False
                break
            gx, gp = metric.Tt(*Gn)
            c = 0.5 * h if leap == nl - 1 else h
            rx, rp = rx - c * gx, rp - c * gp
        alpha = 0.0
        if ok:
            vx, vp = metric.Hinv(rx, rp)
            alpha = min(1.0, np.exp(H0 - (Un + 0.5 * (np.sum(rx * vx) + rp @ vp))))
        if rng.random() < alpha:
            x0, p, e, U, G = zx0, zp, ze, Un, Gn
        if it < warmup:
            hmc_adapt(adapt, sched, it, alpha > 0.0, alpha, np.inf)
            if it == warmup - 1:
                adapt.step[0] = np.exp(adapt.dual[2])
        draws.append(np.concatenate([x0, p]))
        accs.append(alpha)
        nls.append(nl)
        if it % 10 == 0:
            print(f"{it} {time.time() - t0:.1f} s, step {adapt.step[0]:.4g}, {nl} leapfrog, acceptance {np.mean(accs[-10:]):.2f}, "
                  f"U {U:.1f}", flush=True)  # fmt: skip
    return np.array(draws[warmup:]), np.array(accs[warmup:]), np.array(nls[warmup:]), float(adapt.step[0]), time.time() - t0


def check_gradient(post, start, rng):
    """Directional derivatives of U against central differences in x0, p and eps; returns the largest relative error."""
    U, G = post.value_and_grad(*start)
    if G is None:
        _, p, _ = start
        at = [f"{n} = {v:g} (bounds {lo:g}, {hi:g})" for n, v, lo, hi in zip(post.problem.model.param_names, p, post.lo, post.hi)
              if not lo < v < hi]  # fmt: skip
        raise SystemExit("check: U is infinite at the start: "
                         + ("; ".join(at) if at else "the forward solve failed")
                         + " (a short --m can put the minimum on a bound; the default m = 5000 does not)")  # fmt: skip
    worst = 0.0
    for i, h in ((0, 1e-4), (1, 1e-4), (2, 1e-5)):
        d = rng.standard_normal(start[i].shape) * (np.abs(start[i]) * 1e-3 + 1e-4 if i < 2 else 1.0)
        up = [s.copy() for s in start]
        dn = [s.copy() for s in start]
        up[i] = start[i] + h * d
        dn[i] = start[i] - h * d
        fd = (post.value_and_grad(*up, grad=False)[0] - post.value_and_grad(*dn, grad=False)[0]) / (2 * h)
        an = float(np.sum(G[i] * d))
        worst = max(worst, abs(fd - an) / max(abs(an), 1e-12))
        print(f"{('x0', 'p', 'eps')[i]}: finite differences {fd:.10g}, adjoint {an:.10g}", flush=True)
    return worst


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(be.ROOT / "config" / "nakl.yaml"))
    ap.add_argument("--m", type=int, default=5000)
    ap.add_argument("--state", help=".npz with the start's path and params")
    ap.add_argument("--warmup", type=int, default=60)
    ap.add_argument("--record", type=int, default=300)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--trajectory", type=float, default=2.4)
    ap.add_argument("--max-leapfrog", type=int, default=200)
    ap.add_argument("--metric-from-state", action="store_true",
                    help="H: the factor (band, border) saved in --state, not the Gauss-Newton Hessian at the start")
    ap.add_argument("--check", action="store_true", help="only check the gradient against finite differences")
    args = ap.parse_args(argv)
    raw = overlaid(be.ROOT / "config" / "config.yaml", [Path(args.config)])
    raw["twin"]["m"] = args.m
    cfg = config.from_dict(raw)
    data = twin_data(cfg, m_pred=0)
    problem = make_problem(cfg, data)
    if args.state:
        s = np.load(args.state)
        X, params = s["path"], s["params"]
    else:
        X, params = be.start_point("nakl", cfg, problem, data)
    post = ModelErrorPosterior(problem)
    start = post.to_z(X, params)
    if args.check:
        worst = check_gradient(post, start, np.random.default_rng(1))
        print(json.dumps({"gradient_relative_error": worst}))
        return 0 if worst < 1e-3 else 1
    factor = (s["band"], s["border"]) if args.metric_from_state else None
    metric = PushedForwardMetric(post, X, params, factor)
    draws, acc, nls, step, seconds = sample(post, metric, start, args.warmup, args.record, args.seed, args.trajectory,
                                            args.max_leapfrog)  # fmt: skip
    ess = be.az.ess(be.az.convert_to_dataset(draws[None]), method="bulk")["x"].values
    D = problem.D
    names = [f"x0_{a}" for a in range(D)] + list(problem.model.param_names)
    print(json.dumps({"ess": dict(zip(names, np.round(ess, 1).tolist())),
                      "sd": dict(zip(names, draws.std(0).tolist())), "step": float(step),
                      "acceptance": float(acc.mean()), "leapfrog_per_transition": float(nls.mean()),
                      "seconds": seconds, "record": args.record}))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
