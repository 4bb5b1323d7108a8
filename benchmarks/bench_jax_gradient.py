"""The cost of one compiled JAX gradient of A0 on the main experiment's posterior, and of
depi's own gradient: what NUTS's cost per leapfrog step starts from.

The potential is ``bench_ess.jax_potential`` (A0 of config/config.yaml's twin problem in
jax.numpy, float64). ``jax.grad`` of it is applied 20,000 times inside one jitted
``lax.fori_loop`` (compiled first, then timed), so Python dispatch is excluded; depi's
``Problem.gradient`` is timed over as many calls. Prints one JSON line:
``{"jax_grad_us", "jax_grad_cpu_us", "depi_grad_us", "jax", "numpyro"}``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

N = 20_000


def main() -> None:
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
    z0 = {"x": jnp.asarray(data.truth[: m + 1]), "f": jnp.asarray(8.17)}

    @jax.jit
    def loop(z):
        def body(i, z):
            g = grad(z)
            return {"x": z["x"] - 1e-9 * g["x"], "f": z["f"] - 1e-9 * g["f"]}

        return jax.lax.fori_loop(0, N, body, z)

    loop(z0)["f"].block_until_ready()  # compile
    w, c = time.perf_counter(), time.process_time()
    loop(z0)["f"].block_until_ready()
    jax_us, jax_cpu_us = (time.perf_counter() - w) / N * 1e6, (time.process_time() - c) / N * 1e6

    path, params = np.ascontiguousarray(data.truth[: m + 1]), np.array([8.17])
    problem.gradient(path, params)  # compile
    w = time.perf_counter()
    for _ in range(N):
        problem.gradient(path, params)
    depi_us = (time.perf_counter() - w) / N * 1e6
    print(json.dumps({"jax_grad_us": jax_us, "jax_grad_cpu_us": jax_cpu_us, "depi_grad_us": depi_us,
                      "jax": jax.__version__, "numpyro": numpyro.__version__}))  # fmt: skip


if __name__ == "__main__":
    main()
