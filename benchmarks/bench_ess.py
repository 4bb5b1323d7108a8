"""Effective samples per second: single-site Metropolis, depi's HMC and NumPyro's NUTS on
one posterior, from one starting path, in one run; and whether the two depi kernels agree.

The posterior is the default experiment's (``config/config.yaml``: Lorenz96, D = 20,
m = 80, its twin data). Every sampler starts from the same path: the lowest of the
relaxations the default burn-in performs (the right basin). ESS (arviz, bulk) is of f and
of the worst path value x_a(n) over one long chain each.

Samplers (run lengths times ``--scale``):

- ``metropolis``: depi's single-site Metropolis, 20,000 adapting sweeps at beta = 1, then
  800,000 recorded sweeps, every 50th kept.
- ``hmc``: depi's Gauss-Newton-preconditioned HMC with config/config.yaml's kernel
  settings (8 leapfrog steps, 1,000 warm-up transitions) but started directly from the
  relaxed minimum (no seeding relaxations, no Metropolis sweeps) and every transition
  kept (thin 1); 20,000 recorded transitions. Its time includes building and factoring
  the mass matrix.
- ``mala``: depi's preconditioned MALA (one leapfrog step per transition) with the same
  settings and start as ``hmc``, 8 x 20,000 recorded transitions (as many gradients as
  HMC's), every 8th kept (20,000 draws, one per 8 gradients as for HMC).
- ``nuts``: NumPyro's NUTS through its standard API at its defaults:
  ``MCMC(NUTS(potential_fn=U), num_warmup=500, num_samples=4000, num_chains=1)`` in
  float64, where U(X, f) is A0 of the same problem written in jax.numpy (+inf outside
  f's bounds: the same target, exp(-A0) times a uniform prior on f, on (X, f) directly).
  Before sampling, U and its gradient are checked against depi's ``Problem.action`` and
  ``Problem.gradient`` at the start point (relative 1e-9). The chain is
  ``mcmc.warmup(..., collect_warmup=True)`` then ``mcmc.run(...)``, which is what
  ``mcmc.run`` alone does in one loop; split so that the leapfrog steps of the warm-up
  are counted too (``mcmc.get_extra_fields()["num_steps"]`` after each).

Time: wall seconds (and CPU seconds of this process) of warm-up / adaptation plus
sampling, compilation excluded. depi's kernels are run once on a copy first (Numba).
NumPyro: the same warmup + run sequence is run once beforehand on the same MCMC object,
with the same lengths, to compile (its time is reported as ``compile_run_seconds``);
the timed sequence then starts from the same start point and redoes warm-up. XLA
compilations are counted during the timed sequence (``timed_compiles``, jax.monitoring);
it is 0 when the compiled loop body was reused. A first *short* run would not do: the
collection arrays are sized by num_samples, and a changed num_samples recompiles
(measured with jax.monitoring, 200 warm-up steps, the same NUTS kernel object: a
num_samples=300 run after a num_samples=10 one made 13 XLA compilations, 13.2 s of
compile events; even with an unchanged num_samples a new MCMC object recompiles its
loop body, 1 compilation, 10 s; only the same MCMC object reused made 0).
MCMC's default ``progress_bar=True`` is kept: the loop body is then one jitted
transition called from Python per draw (tqdm on stderr), cached across runs.
``progress_bar=False`` compiles the whole loop into one call instead but recompiles it on
every ``run()`` (a new jit wrapper each time); with its compile events subtracted it
took the same time (16.5 s against 16.4 s for 200 + 300 steps, load about 10), so the
per-draw Python dispatch of the default costs nothing measurable here.

Microseconds per leapfrog step: NUTS: seconds / leapfrog steps of warm-up and sampling;
depi HMC: seconds / ((warm-up + recorded transitions) x leapfrog steps); Metropolis:
microseconds per sweep (of all 1,621 sites) instead. Ratios printed: depi HMC / NUTS for
ESS/s of f and of the worst value, and for us per leapfrog step.

Agreement: on this posterior the conditional means and RMS of every x_a(n) and f from
Metropolis and HMC must agree within Monte Carlo error: |difference| / sqrt(MCSE_1^2 +
MCSE_2^2) below ``--z`` (default 4.5: with 1,621 values, a false alarm about 1% of the
time) for all values. The script exits with status 1 when they do not.

    python benchmarks/bench_ess.py [--scale 1.0] [--no-nuts] [--z 4.5]

Needs NumPyro and JAX for the NUTS row (``pip install -e '.[bench]'`` from the repository
root). Output: one line per sampler with all its figures, then ``ratios``, then
``agreement``; the last line is one JSON object: each sampler -> {"ess_per_s_f",
"ess_per_s_worst", "us_per_leapfrog"} (for metropolis the last is per sweep).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import arviz as az
import numpy as np

from depi import config
from depi.burnin import seed_by_relaxation
from depi.experiment import make_problem, twin_data
from depi.sampler import SamplerSettings, init_state, sample

ROOT = Path(__file__).resolve().parents[1]


def ess_and_mcse(path_draws, f_draws):
    """Bulk ESS of f and of every path value; mean and sd MCSE of all, for one chain."""
    x = np.concatenate([path_draws.reshape(len(f_draws), -1), f_draws[:, None]], axis=1)[None]
    ds = az.convert_to_dataset(x)
    mean, sd = x[0].mean(0), x[0].std(0)
    # MCSE of the sd: that of the mean of its influence function ((x - mean)^2 - sd^2) / (2 sd).
    infl = ((x - mean) ** 2 - sd**2) / (2 * sd)
    return {
        "ess": az.ess(ds, method="bulk")["x"].values,
        "mean": mean,
        "rms": sd,
        "mcse_mean": az.mcse(ds, method="mean")["x"].values,
        "mcse_sd": az.mcse(az.convert_to_dataset(infl), method="mean")["x"].values,
    }


def run_depi(problem, settings, start, record):
    """Warm-up (adaptation) then ``record`` recorded steps from ``start``; time excludes compilation."""
    path, params = start
    state = init_state(problem, settings, 0)
    state.path, state.params = path.copy(), params.copy()
    warm = state.copy()
    sample(
        problem, settings, warm, min(settings.burnin_sweeps + 2, settings.burnin_sweeps + record)
    )  # compile
    t0, c0 = time.perf_counter(), time.process_time()
    trace = sample(problem, settings, state, settings.burnin_sweeps + record)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    stats = ess_and_mcse(trace.samples_path, trace.samples_params[:, 0])
    rec = trace.trace_sweep >= settings.burnin_sweeps
    return stats, seconds, cpu, float(np.nanmean(trace.accept[rec, 0]))


def jax_potential(problem):
    """U(z) = A0(X, f) for z = {"x": X, "f": f}, +inf outside f's bounds, in jax.numpy (float64)."""
    import jax.numpy as jnp

    if problem.model.name != "lorenz96" or problem.measurement != "gaussian" or problem.K != 1:
        raise NotImplementedError(
            "the JAX potential is written for Lorenz96 with Gaussian measurement errors"
        )
    y, mask = jnp.asarray(problem.y0), jnp.asarray(problem.obs.mask)
    dt, Rm, Rf = float(problem.dt), float(problem.Rm), float(problem.Rf)
    lo, hi = float(problem.lo[0]), float(problem.hi[0])

    def lorenz96(x, f):  # F_b = x[b-1] (x[b+1] - x[b-2]) - x[b] + f, cyclic in b
        return jnp.roll(x, 1, -1) * (jnp.roll(x, -1, -1) - jnp.roll(x, 2, -1)) - x + f

    def potential(z):
        X, f = z["x"], z["f"]
        meas = 0.5 * Rm * jnp.sum(jnp.where(mask, (y - X) ** 2, 0.0))
        g = X[1:] - X[:-1] - 0.5 * dt * (lorenz96(X[1:], f) + lorenz96(X[:-1], f))
        a0 = meas + 0.5 * Rf * jnp.sum(g**2)
        return jnp.where((f > lo) & (f < hi), a0, jnp.inf)

    return potential


def run_nuts(problem, start, warmup, draws, seed=0):
    """NumPyro NUTS at its defaults from ``start``; see the module docstring for the timing."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpyro
    from numpyro.infer import MCMC, NUTS

    numpyro.enable_x64()
    compiles = [0]

    def count(event, duration, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles[0] += 1

    jax.monitoring.register_event_duration_secs_listener(count)

    potential = jax_potential(problem)
    z0 = {"x": jax.numpy.asarray(start[0], dtype=jax.numpy.float64),
          "f": jax.numpy.asarray(float(start[1][0]), dtype=jax.numpy.float64)}  # fmt: skip
    # The same potential as depi's: value and gradient at the start point.
    u, grad = jax.value_and_grad(potential)(z0)
    a0, g_path, g_params = problem.gradient(*start)
    assert abs(float(u) - problem.action(*start)) <= 1e-9 * abs(a0), (float(u), problem.action(*start))
    assert np.max(np.abs(np.asarray(grad["x"]) - g_path)) <= 1e-9 * np.max(np.abs(g_path))
    assert abs(float(grad["f"]) - g_params[0]) <= 1e-9 * max(abs(g_params[0]), np.max(np.abs(g_path)))

    mcmc = MCMC(NUTS(potential_fn=potential), num_warmup=warmup, num_samples=draws, num_chains=1)
    key_warmup, key_run = jax.random.split(jax.random.PRNGKey(seed))
    fields = ("num_steps", "diverging", "accept_prob")

    def chain():
        mcmc.warmup(key_warmup, init_params=z0, extra_fields=("num_steps",), collect_warmup=True)
        warm_steps = int(np.asarray(mcmc.get_extra_fields()["num_steps"]).sum())
        mcmc.run(key_run, extra_fields=fields)
        jax.block_until_ready(mcmc.get_samples())
        return warm_steps

    t0 = time.perf_counter()
    chain()  # compiles
    compile_run = time.perf_counter() - t0
    n0 = compiles[0]
    t0, c0 = time.perf_counter(), time.process_time()
    warm_steps = chain()
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    timed_compiles = compiles[0] - n0
    samples, extra = mcmc.get_samples(), mcmc.get_extra_fields()
    steps = np.asarray(extra["num_steps"])
    return {"path": np.asarray(samples["x"]), "f": np.asarray(samples["f"]), "seconds": seconds, "cpu": cpu,
            "leapfrog": warm_steps + int(steps.sum()), "warmup_leapfrog": warm_steps,
            "steps_per_draw": float(steps.mean()), "accept": float(np.asarray(extra["accept_prob"]).mean()),
            "divergences": int(np.asarray(extra["diverging"]).sum()), "compile_run_seconds": compile_run,
            "timed_compiles": timed_compiles}  # fmt: skip


def row(stats, seconds, cpu, steps, **extra):
    ess = stats["ess"]
    return {"ess_per_s_f": float(ess[-1] / seconds), "ess_per_s_worst": float(ess[:-1].min() / seconds),
            "us_per_leapfrog": 1e6 * seconds / steps, "ess_f": float(ess[-1]), "ess_worst": float(ess[:-1].min()),
            "seconds": float(seconds), "cpu_seconds": float(cpu), **extra}  # fmt: skip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scale", type=float, default=1.0, help="run lengths relative to the defaults")
    ap.add_argument("--no-nuts", action="store_true")
    ap.add_argument("--z", type=float, default=4.5)
    args = ap.parse_args(argv)
    print(f"load average at start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}", flush=True)

    cfg = config.load(ROOT / "config" / "config.yaml")
    data = twin_data(cfg, m_pred=0)
    problem = make_problem(cfg, data)
    start = seed_by_relaxation(problem, cfg.sampler, np.random.default_rng(0))[:2]
    print(f"start: relaxed path, A0 = {problem.action(*start):.2f}, f = {start[1][0]:.3f}", flush=True)

    sc = args.scale
    results = {}
    met = SamplerSettings(kernel="metropolis", burnin="paper", anneal_sweeps=0, settle_sweeps=int(20_000 * sc),
                          thin=50, trace_stride=100)  # fmt: skip
    record = int(800_000 * sc)
    s_met, sec, cpu, acc = run_depi(problem, met, start, record)
    results["metropolis"] = row(s_met, sec, cpu, met.burnin_sweeps + record, accept=acc,
                                sweeps=met.burnin_sweeps + record, step="sweep")  # fmt: skip
    print("metropolis", json.dumps(results["metropolis"]), flush=True)

    # From the start directly: no Metropolis sweeps, HMC warm-up (preconditioner, step) only.
    hmc_settings = SamplerSettings(**{**vars(cfg.sampler), "kernel": "hmc", "burnin": "paper", "anneal_sweeps": 0,
                                      "settle_sweeps": 0, "thin": 1, "trace_stride": 100})  # fmt: skip
    record = int(20_000 * sc)
    s_hmc, sec, cpu, acc = run_depi(problem, hmc_settings, start, record)
    n_trans = hmc_settings.burnin_sweeps + record
    results["hmc"] = row(s_hmc, sec, cpu, n_trans * hmc_settings.hmc_leapfrog, accept=acc, transitions=n_trans,
                         leapfrog_per_transition=hmc_settings.hmc_leapfrog, step="leapfrog")  # fmt: skip
    print("hmc", json.dumps(results["hmc"]), flush=True)

    # MALA: HMC's settings with one leapfrog step per transition, as many gradients as HMC.
    mala_settings = SamplerSettings(**{**vars(hmc_settings), "kernel": "mala", "thin": hmc_settings.hmc_leapfrog})
    record = int(20_000 * sc) * hmc_settings.hmc_leapfrog
    s_mala, sec, cpu, acc = run_depi(problem, mala_settings, start, record)
    n_trans = mala_settings.burnin_sweeps + record
    results["mala"] = row(s_mala, sec, cpu, n_trans, accept=acc, transitions=n_trans, leapfrog_per_transition=1,
                          step="leapfrog")  # fmt: skip
    print("mala", json.dumps(results["mala"]), flush=True)

    if not args.no_nuts:
        try:
            import jax  # noqa: F401
            import numpyro  # noqa: F401
        except ImportError as exc:
            print(f"nuts: skipped, NumPyro not importable ({exc})")
        else:
            r = run_nuts(problem, start, warmup=500, draws=int(4_000 * sc))
            s_nuts = ess_and_mcse(r["path"], r["f"])
            results["nuts"] = row(s_nuts, r["seconds"], r["cpu"], r["leapfrog"], accept=r["accept"],
                                  leapfrog=r["leapfrog"], warmup_leapfrog=r["warmup_leapfrog"],
                                  steps_per_draw=r["steps_per_draw"], divergences=r["divergences"],
                                  compile_run_seconds=r["compile_run_seconds"], timed_compiles=r["timed_compiles"],
                                  step="leapfrog")  # fmt: skip
            print("nuts", json.dumps(results["nuts"]), flush=True)
            if r["timed_compiles"]:
                print(
                    f"WARNING: {r['timed_compiles']} XLA compilations inside the timed NUTS run", flush=True
                )
            print("ratios", json.dumps({
                "hmc_over_nuts_ess_per_s_f": results["hmc"]["ess_per_s_f"] / results["nuts"]["ess_per_s_f"],
                "hmc_over_nuts_ess_per_s_worst": results["hmc"]["ess_per_s_worst"] / results["nuts"]["ess_per_s_worst"],
                "hmc_over_nuts_us_per_leapfrog": results["hmc"]["us_per_leapfrog"] / results["nuts"]["us_per_leapfrog"],
            }), flush=True)  # fmt: skip
    print(f"load average at end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}", flush=True)

    z_mean = (s_hmc["mean"] - s_met["mean"]) / np.hypot(s_hmc["mcse_mean"], s_met["mcse_mean"])
    z_rms = (s_hmc["rms"] - s_met["rms"]) / np.hypot(s_hmc["mcse_sd"], s_met["mcse_sd"])
    agree = bool(np.abs(z_mean).max() < args.z and np.abs(z_rms).max() < args.z)
    # Power: the same comparison would have failed had HMC's spread been 5 % wider.
    z_wide = (1.05 * s_hmc["rms"] - s_met["rms"]) / np.hypot(s_hmc["mcse_sd"], s_met["mcse_sd"])
    agreement = {"max_abs_z_mean": float(np.abs(z_mean).max()), "max_abs_z_rms": float(np.abs(z_rms).max()),
                            "z_limit": args.z, "values": int(z_mean.size), "agree": agree,
                            "max_abs_z_rms_if_5pct_wider": float(np.abs(z_wide).max()),
                            "f_metropolis": [float(s_met["mean"][-1]), float(s_met["rms"][-1])],
                            "f_hmc": [float(s_hmc["mean"][-1]), float(s_hmc["rms"][-1])]}  # fmt: skip
    print("agreement", json.dumps(agreement))
    keep = ("ess_per_s_f", "ess_per_s_worst", "us_per_leapfrog")
    print(
        json.dumps({k: {f: v[f] for f in keep} for k, v in results.items()})
    )  # the last line: sampler -> figures
    return 0 if agree else 1


if __name__ == "__main__":
    sys.exit(main())
