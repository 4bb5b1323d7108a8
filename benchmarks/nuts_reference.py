"""Reference NUTS (NumPyro) sampler for the Lorenz96 path-integral posterior, for ESS/s benchmarks.

Target: exp(-A0(X, f)) * Uniform(f; lo, hi), flat prior on the path X (m+1, D), where
  A0 = sum_mask Rm/2 (y - X)^2 + Rf/2 sum_n |X[n+1] - X[n] - dt/2 (F(X[n+1], f) + F(X[n], f))|^2.
NUTS works on z = {"x": X, "u": u}, f = lo + (hi - lo) sigmoid(u) (NumPyro's transform for a
Uniform site), so U(z) = A0 + softplus(u) + softplus(-u) includes the log-Jacobian; this equals
the potential NumPyro derives from the equivalent numpyro model (checked: difference 0.0).
Sampler: NumPyro's NUTS kernel, `numpyro.infer.hmc.hmc(algo="NUTS")` (what `numpyro.infer.NUTS`
wraps), `init_kernel` defaults = NUTS-class defaults: step size adapted by dual averaging to
target_accept_prob 0.8, diagonal mass matrix (windowed, regularized), max_tree_depth 10.

Compilation exclusion: the whole chain (init, `warmup` adaptation steps in a `lax.fori_loop`,
`draws` steps in a `lax.scan`) is one function compiled ahead of time with
`jax.jit(...).lower(...).compile()` (= `compile_seconds`). `seconds` times only the call of the
compiled executable up to `jax.block_until_ready` of its outputs: warm-up included, tracing and
compiling excluded. Executables are cached per ((m+1, D), warmup, draws); data and dt, Rm, Rf,
lo, hi are runtime arguments. Evidence: XLA backend-compile events are counted during the timed
call (`timed_compiles`, 0 in practice), and a warmup=2, draws=2 run times at ~2 ms.
Why not `numpyro.infer.MCMC`: with progress_bar=False it re-jits its loop on every `run()` (the
same listener saw ~3.7 s of compiling in an identical second run of the same MCMC object); with
progress_bar=True the step is reused but each iteration pays Python dispatch + tqdm overhead.
"""
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax import lax  # noqa: E402
from numpyro.infer.hmc import hmc  # noqa: E402

_COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"
_n_compiles = [0]  # running count of XLA backend compilations in this process


def _count_compiles(event, duration, **kwargs):
    if event == _COMPILE_EVENT:
        _n_compiles[0] += 1


jax.monitoring.register_event_duration_secs_listener(_count_compiles)


def lorenz96(x, f):
    """F_b(x, f) = x[b-1] (x[b+1] - x[b-2]) - x[b] + f, cyclic along the last axis."""
    return jnp.roll(x, 1, -1) * (jnp.roll(x, -1, -1) - jnp.roll(x, 2, -1)) - x + f


def action(X, f, y, mask, dt, Rm, Rf):
    """A0(X, f): measurement term plus trapezoidal model-error term."""
    meas = 0.5 * Rm * jnp.sum(jnp.where(mask, (y - X) ** 2, 0.0))
    g = X[1:] - X[:-1] - 0.5 * dt * (lorenz96(X[1:], f) + lorenz96(X[:-1], f))
    return meas + 0.5 * Rf * jnp.sum(g ** 2)


def _chain(key, z0, y, mask, c, *, warmup, draws):
    """One NUTS chain; c = (dt, Rm, Rf, lo, hi). Returns per-draw (X, f, accept, steps, diverging)."""
    dt, Rm, Rf, lo, hi = c
    to_f = lambda u: lo + (hi - lo) * jax.nn.sigmoid(u)  # noqa: E731

    def potential(z):  # -log density in (X, u); softplus terms = -log|df/du| (+ const)
        u = z["u"]
        return action(z["x"], to_f(u), y, mask, dt, Rm, Rf) + jax.nn.softplus(u) + jax.nn.softplus(-u)

    init_kernel, sample_kernel = hmc(potential_fn=potential, algo="NUTS")
    state = init_kernel(z0, num_warmup=warmup, rng_key=key)  # defaults = NUTS class defaults
    state = lax.fori_loop(0, warmup, lambda i, s: sample_kernel(s), state)

    def step(s, _):
        s = sample_kernel(s)
        return s, (s.z["x"], to_f(s.z["u"]), s.accept_prob, s.num_steps, s.diverging)

    return lax.scan(step, state, None, length=draws)[1]


_CACHE = {}  # (shape, warmup, draws) -> (compiled executable, compile seconds)


def run_nuts(y0, mask, dt, Rm, Rf, lo, hi, init_path, init_f, warmup, draws, seed=0) -> dict:
    """y0, mask: (m+1, D) float64 / bool arrays (y0 zero where unobserved); one chain from
    (init_path, init_f), lo < init_f < hi. Returns path (draws, m+1, D), f (draws,), seconds
    (warm-up + sampling, compilation excluded), compile_seconds (of the executable used, paid
    once per shape/warmup/draws), accept / steps_per_draw (means over draws), divergences (in
    draws) and timed_compiles (backend compiles seen inside the timed call; should be 0)."""
    y, msk = jnp.asarray(y0, jnp.float64), jnp.asarray(mask, bool)
    c = tuple(jnp.asarray(v, jnp.float64) for v in (dt, Rm, Rf, lo, hi))
    p = (float(init_f) - lo) / (hi - lo)
    z0 = {"x": jnp.asarray(init_path, jnp.float64), "u": jnp.asarray(np.log(p / (1 - p)))}
    key = jax.random.PRNGKey(seed)
    ck = (y.shape, int(warmup), int(draws))
    if ck not in _CACHE:
        t0 = time.perf_counter()
        fn = jax.jit(_chain, static_argnames=("warmup", "draws"))
        _CACHE[ck] = (fn.lower(key, z0, y, msk, c, warmup=int(warmup), draws=int(draws)).compile(),
                      time.perf_counter() - t0)
    compiled, compile_seconds = _CACHE[ck]
    jax.block_until_ready((key, z0, y, msk, c))  # inputs on device before the clock starts
    n0 = _n_compiles[0]
    t0 = time.perf_counter()
    out = jax.block_until_ready(compiled(key, z0, y, msk, c))  # warm-up + draws, no compiling
    seconds = time.perf_counter() - t0
    X, f, acc, steps, div = (np.asarray(a) for a in out)
    return {"path": X, "f": f, "seconds": seconds, "compile_seconds": compile_seconds,
            "accept": float(acc.mean()), "steps_per_draw": float(steps.mean()),
            "divergences": int(div.sum()), "timed_compiles": _n_compiles[0] - n0}


def _np_action_and_grad(X, f, y, mask, dt, Rm, Rf):
    """Plain NumPy A0 and its analytic gradient (explicit cyclic indices, no jnp.roll)."""
    b, D = np.arange(X.shape[1]), X.shape[1]
    im1, ip1, im2, ip2 = (b - 1) % D, (b + 1) % D, (b - 2) % D, (b + 2) % D
    F = lambda x: x[:, im1] * (x[:, ip1] - x[:, im2]) - x + f  # noqa: E731
    # J(x)^T v, from dF_b/dx_{b-1} = x_{b+1} - x_{b-2}, dF_b/dx_{b+1} = x_{b-1}, dF_b/dx_{b-2} = -x_{b-1}
    JTv = lambda x, v: (v[:, ip1] * (x[:, ip2] - x[:, im1]) + v[:, im1] * x[:, im2]  # noqa: E731
                        - v[:, ip2] * x[:, ip1] - v)
    g = X[1:] - X[:-1] - 0.5 * dt * (F(X[1:]) + F(X[:-1]))
    A = 0.5 * Rm * np.sum(mask * (y - X) ** 2) + 0.5 * Rf * np.sum(g ** 2)
    gX = -Rm * mask * (y - X)
    gX[1:] += Rf * (g - 0.5 * dt * JTv(X[1:], g))
    gX[:-1] += Rf * (-g - 0.5 * dt * JTv(X[:-1], g))
    return A, gX, -Rf * dt * np.sum(g)


if __name__ == "__main__":
    import arviz as az

    T0 = time.perf_counter()
    D, m, dt, Rm, Rf, lo, hi, f_true, sigma = 20, 80, 0.05, 8.0, 100.0, 0.0, 20.0, 8.17, 0.353
    rng = np.random.default_rng(1)
    L96 = lambda x: np.roll(x, 1) * (np.roll(x, -1) - np.roll(x, 2)) - x + f_true  # noqa: E731

    def rk4(x):
        k1 = L96(x); k2 = L96(x + dt / 2 * k1); k3 = L96(x + dt / 2 * k2); k4 = L96(x + dt * k3)  # noqa
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    traj = [rng.normal(size=D)]
    for _ in range(2000 + m):  # 2000 spin-up steps onto the attractor, then the m+1 true states
        traj.append(rk4(traj[-1]))
    truth = np.array(traj[2000:])
    mask = np.zeros((m + 1, D), bool)
    mask[::2, [0, 3, 5, 8, 10, 13, 15, 18]] = True
    y0 = np.where(mask, truth + sigma * rng.normal(size=truth.shape), 0.0)

    # Check the JAX action and jax.grad against the NumPy formula on a random path.
    Xr, fr = 3.0 * rng.normal(size=(m + 1, D)), rng.uniform(lo, hi)
    A_np, gX_np, gf_np = _np_action_and_grad(Xr, fr, y0, mask, dt, Rm, Rf)
    A_jx, (gX_jx, gf_jx) = jax.value_and_grad(action, argnums=(0, 1))(Xr, fr, y0, mask, dt, Rm, Rf)
    assert abs(A_jx - A_np) <= 1e-9 * abs(A_np)
    assert np.max(np.abs(gX_jx - gX_np)) <= 1e-9 * np.max(np.abs(gX_np))
    assert abs(gf_jx - gf_np) <= 1e-9 * abs(gf_np)
    print(f"action/grad check passed (A0 = {A_np:.6e})")

    r = run_nuts(y0, mask, dt, Rm, Rf, lo, hi, truth + 0.01 * rng.normal(size=truth.shape), 8.0,
                 warmup=500, draws=2000, seed=0)
    ess_f = float(az.ess(r["f"][None]))
    ess_x = float(az.ess(az.convert_to_dataset({"x": r["path"][None]}))["x"].min())
    for k in ("seconds", "compile_seconds", "steps_per_draw", "accept", "divergences", "timed_compiles"):
        print(f"{k}: {r[k]:.4g}")
    print(f"f mean {r['f'].mean():.4f} sd {r['f'].std():.4f}")
    print(f"ESS f: {ess_f:.1f} ({ess_f / r['seconds']:.2f}/s); min ESS path: {ess_x:.1f} "
          f"({ess_x / r['seconds']:.2f}/s)")
    print(f"demo total wall time: {time.perf_counter() - T0:.1f} s")
