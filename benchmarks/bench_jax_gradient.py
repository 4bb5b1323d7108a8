"""The cost of one compiled JAX gradient of A0 on the main experiment's posterior, of
depi's own gradient, and of NumPyro's NUTS machinery alone: what NUTS's cost per leapfrog
step on this machine is made of.

The potential is ``bench_ess.jax_potential`` (A0 of config/config.yaml's twin problem in
jax.numpy, float64). ``jax.grad`` of it is applied 20,000 times inside one jitted
``lax.fori_loop`` (compiled first, then timed), so Python dispatch is excluded; depi's
``Problem.gradient`` is timed over as many calls. The NUTS floor is
``bench_ess.run_nuts``'s own sequence (``MCMC(NUTS(potential_fn=U))`` at its defaults,
500 warm-up + 4,000 draws, compiled by a first run, the second timed) on a potential
that costs almost nothing but, like a path, is correlated along its index: the Gaussian
U = (sum_i x_i^2 + 1,000 sum_i (x_{i+1} - x_i)^2) / 2 of the posterior's dimension, which
a diagonal mass matrix cannot whiten, so that NUTS builds long trees (about as many steps
per draw as on the paper's posterior) and the per-draw Python dispatch of its default
progress bar is spread as thinly as there; its microseconds per leapfrog step are what
NUTS costs here before any model. ``--no-floor`` skips it (about a minute). Prints one JSON line:
``{"jax_grad_us", "jax_grad_cpu_us", "depi_grad_us", "nuts_floor_us", "nuts_floor_steps_per_draw",
"dimension", "jax", "numpyro"}``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

N = 20_000


def nuts_floor(dimension: int) -> tuple[float, float]:
    """(wall us per leapfrog step, leapfrog steps per draw) of NumPyro's NUTS at its defaults
    on a path-like Gaussian of ``dimension`` values, timed as ``bench_ess.run_nuts`` times."""
    import jax
    import jax.numpy as jnp
    from numpyro.infer import MCMC, NUTS

    def potential(z):
        x = z["x"]
        return 0.5 * (jnp.sum(x**2) + 1000.0 * jnp.sum(jnp.diff(x) ** 2))

    mcmc = MCMC(NUTS(potential_fn=potential), num_warmup=500, num_samples=4000, num_chains=1)
    z0 = {"x": jnp.full(dimension, 0.1)}

    def chain():
        mcmc.warmup(jax.random.PRNGKey(0), init_params=z0, extra_fields=("num_steps",), collect_warmup=True)
        steps = int(np.asarray(mcmc.get_extra_fields()["num_steps"]).sum())
        mcmc.run(jax.random.PRNGKey(1), extra_fields=("num_steps",))
        jax.block_until_ready(mcmc.get_samples())
        return steps + int(np.asarray(mcmc.get_extra_fields()["num_steps"]).sum())

    chain()  # compiles
    w = time.perf_counter()
    steps = chain()
    return (time.perf_counter() - w) / steps * 1e6, steps / 4500


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--no-floor", action="store_true", help="skip the NUTS floor (a trivial potential)")
    args = ap.parse_args(argv)
    import jax
    import jax.numpy as jnp
    import numpyro

    jax.config.update("jax_enable_x64", True)
    from bench_ess import ROOT, jax_potential

    from depi import config
    from depi.experiment import make_problem, twin_data

    cfg = config.load(ROOT / "config" / "config.yaml")
    m = cfg.twin.m
    data = twin_data(cfg, m_pred=0)
    problem = make_problem(cfg, data)
    grad = jax.grad(jax_potential(problem))
    z0 = {"x": jnp.asarray(data.truth[: m + 1]), "p": jnp.asarray(np.asarray(data.params, dtype=float))}

    @jax.jit
    def loop(z):
        def body(i, z):
            g = grad(z)
            return {"x": z["x"] - 1e-9 * g["x"], "p": z["p"] - 1e-9 * g["p"]}

        return jax.lax.fori_loop(0, N, body, z)

    loop(z0)["p"].block_until_ready()  # compile
    w, c = time.perf_counter(), time.process_time()
    loop(z0)["p"].block_until_ready()
    jax_us, jax_cpu_us = (time.perf_counter() - w) / N * 1e6, (time.process_time() - c) / N * 1e6

    path, params = np.ascontiguousarray(data.truth[: m + 1]), np.asarray(data.params, dtype=float)
    problem.gradient(path, params)  # compile
    w = time.perf_counter()
    for _ in range(N):
        problem.gradient(path, params)
    depi_us = (time.perf_counter() - w) / N * 1e6
    dimension = path.size + params.size
    floor, per_draw = (None, None) if args.no_floor else nuts_floor(dimension)
    print(json.dumps({"jax_grad_us": jax_us, "jax_grad_cpu_us": jax_cpu_us, "depi_grad_us": depi_us,
                      "nuts_floor_us": floor, "nuts_floor_steps_per_draw": per_draw, "dimension": dimension,
                      "jax": jax.__version__, "numpyro": numpyro.__version__}))  # fmt: skip


if __name__ == "__main__":
    main()
