"""Effective samples per second on one posterior: depi's default kernel against NumPyro's
NUTS (diagonal and dense mass matrix), and on the paper's posterior also single-site
Metropolis and MALA, with a check that Metropolis and HMC agree.

``--experiment`` picks the posterior: ``paper`` (``config/config.yaml``: Lorenz96, D = 20,
m = 80), ``prediction`` (``config/prediction.yaml``: the same data, the window running
to t = 6 with observations only to t = 4), ``lorentzian`` (``config/lorentzian.yaml``)
or ``nakl`` (``config/nakl.yaml``: the neuron, m = 5000, 19 parameters). Every sampler
starts from the same point: the lowest of the relaxations the default burn-in performs
(the right basin); for nakl, whose seeding does not reach it yet, the minimum relaxed
(damped Gauss-Newton) from the truth. ESS (arviz, bulk) is of the worst parameter and of
the worst path value x_a(n), over one long chain each.

Samplers (run lengths times ``--scale``):

- ``hmc``: depi's default kernel, HMC preconditioned by the Gauss-Newton Hessian, with
  the kernel settings the workflow runs for the experiment (its file over config.yaml,
  as ``snakemake --configfile`` merges them; config.yaml's own where the experiment runs
  the paper's protocol: integration time 2.4, 1,000 warm-up transitions), started directly from the
  start point (no seeding relaxations) with every transition kept; 20,000 recorded
  transitions. Its time includes building and factoring the mass matrix.
- ``blocks`` (with ``--kernels ... blocks``): depi's opt-in ``kernel: blocks`` with the same
  settings, start and lengths (a sweep: the parameters' move along the path's regression,
  then every time block by one HMC transition). Its leapfrog steps per transition are a
  block's steps plus the parameters' move's (each a whole window's worth of gradients).
- ``nuts``: NumPyro's NUTS through its standard API at its defaults:
  ``MCMC(NUTS(potential_fn=U), num_warmup=500, num_samples=4000, num_chains=1)`` in
  float64, where U(X, p) is A0 of the same problem written in jax.numpy (the model's
  vector field in jax.numpy, the same weights, inputs and measurement term; +inf
  outside the parameters' bounds: the same target, exp(-A0) times a uniform prior on
  (X, p) directly). Before sampling, U is checked against depi's ``Problem.action`` at
  the start point, and U and its gradient against ``Problem.gradient`` at the start with
  its path moved slightly (relative 1e-9; at a minimum the gradient cancels to rounding). The
  chain is ``mcmc.warmup(..., collect_warmup=True)`` then ``mcmc.run(...)``, which is
  what ``mcmc.run`` alone does in one loop; split so that the leapfrog steps of the
  warm-up are counted too (``mcmc.get_extra_fields()["num_steps"]`` after each).
- ``nuts_dense``: the same with ``NUTS(..., dense_mass=True)``, ``--dense-warmup`` (1,000)
  warm-up and ``--dense-draws`` (4,000) draws. It is run once, not twice: its time is
  that run's minus its XLA compile events (jax.monitoring), as one dense run can take
  hours here (on the paper's posterior 2.8 s per draw during warm-up, 1,023 leapfrog
  steps each).
- ``metropolis`` (paper only): depi's single-site Metropolis, 20,000 adapting sweeps at
  beta = 1, then 800,000 recorded sweeps, every 50th kept.
- ``mala`` (paper only): depi's preconditioned MALA with HMC's settings and start,
  k x 20,000 recorded transitions for HMC's k leapfrog steps per transition (as many
  gradients as HMC's; k = ceil(T / eps0) at its adapted step, 8 on the paper's posterior),
  every k-th kept.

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
microseconds per sweep (of all path values) instead. Ratios printed: depi HMC / each
NUTS for ESS/s of the worst parameter and of the worst value, and for us per leapfrog
step.

Agreement (paper only): the conditional means and RMS of every x_a(n) and f from
Metropolis and each of depi's gradient kernels must agree within Monte Carlo error: |difference| / sqrt(MCSE_1^2 +
MCSE_2^2) below ``--z`` (default 4.5: with 1,621 values, a false alarm about 1% of the
time) for all values. The script exits with status 1 when they do not.

    python benchmarks/bench_ess.py [--experiment paper] [--scale 1.0] [--no-nuts] [--no-dense]
        [--dense-warmup 1000] [--dense-draws 4000] [--kernels hmc [blocks]] [--z 4.5]

Needs NumPyro and JAX for the NUTS rows (``pip install -e '.[bench]'`` from the repository
root). Output: one line per sampler with all its figures, then the ratios, then
``agreement``; the last line is one JSON object: ``experiment``, and each sampler ->
{"ess_per_s_params", "ess_per_s_worst", "us_per_leapfrog"} (for metropolis the last is
per sweep).
"""

from __future__ import annotations

import argparse
import dataclasses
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
from depi.guard import overlaid
from depi.kernels import blocks, hmc
from depi.sampler import SamplerSettings, init_state, sample

ROOT = Path(__file__).resolve().parents[1]


def ess_and_mcse(path_draws, param_draws):
    """Bulk ESS of every path value and parameter (parameters last); mean and sd MCSE of
    all, for one chain."""
    n = len(param_draws)
    x = np.concatenate([path_draws.reshape(n, -1), param_draws.reshape(n, -1)], axis=1)[None]
    ds = az.convert_to_dataset(x)
    mean, sd = x[0].mean(0), x[0].std(0)
    # MCSE of the sd: that of the mean of its influence function ((x - mean)^2 - sd^2) / (2 sd).
    infl = ((x - mean) ** 2 - sd**2) / (2 * sd)
    return {
        "ess": az.ess(ds, method="bulk")["x"].values,
        "K": param_draws.reshape(n, -1).shape[1],
        "mean": mean,
        "rms": sd,
        "mcse_mean": az.mcse(ds, method="mean")["x"].values,
        "mcse_sd": az.mcse(az.convert_to_dataset(infl), method="mean")["x"].values,
    }


def run_depi(problem, settings, start, record, seed=0):
    """Warm-up (adaptation) then ``record`` recorded steps from ``start``; time excludes compilation.
    Returns (ESS stats, with ``divergent``: the recorded transitions that diverged, and
    ``record_seconds``: the recording's share of the seconds, seconds, CPU seconds,
    recorded acceptance, the chain's final state). The warm-up and the recording run as
    two calls (the same chain as one: tests/test_chunks.py), so that a gradient kernel's
    cost per step can be taken from the recording alone, where its step count is fixed."""
    path, params = start
    state = init_state(problem, settings, seed)
    state.path, state.params = path.copy(), params.copy()
    # Compile: every phase of the chain for 2 sweeps or transitions, on a copy (a full-length
    # warm-up here would double the cost of a slow posterior's warm-up, e.g. nakl's).
    short = dataclasses.replace(settings, anneal_sweeps=min(settings.anneal_sweeps, 2),
                                settle_sweeps=min(settings.settle_sweeps, 2), hmc_warmup=min(settings.hmc_warmup, 2))
    sample(problem, short, state.copy(), short.burnin_sweeps + 2)
    t0, c0 = time.perf_counter(), time.process_time()
    sample(problem, settings, state, settings.burnin_sweeps)
    t1 = time.perf_counter()
    trace = sample(problem, settings, state, record)
    t2 = time.perf_counter()
    seconds, cpu = t2 - t0, time.process_time() - c0
    stats = ess_and_mcse(trace.samples_path, trace.samples_params)
    stats["divergent"] = int(trace.sample_diverging.sum())
    stats["record_seconds"] = t2 - t1
    rec = trace.trace_sweep >= settings.burnin_sweeps
    return stats, seconds, cpu, float(np.nanmean(trace.accept[rec, 0])), state


def jax_vector_field(model_name: str):
    """F(x, p, u) of a shipped model in jax.numpy, over x : (..., D), for the NUTS baseline
    (a NumPyro user would write their model this way)."""
    import jax.numpy as jnp

    if model_name == "lorenz96":

        def lorenz96(x, p, u):  # F_b = x[b-1] (x[b+1] - x[b-2]) - x[b] + f, cyclic in b
            return jnp.roll(x, 1, -1) * (jnp.roll(x, -1, -1) - jnp.roll(x, 2, -1)) - x + p[0]

        return lorenz96
    if model_name == "nakl":
        from depi.models import nakl as nk

        def nakl(x, p, u):
            V, gates = x[..., 0], x[..., 1:]
            m, h, n = x[..., 1], x[..., 2], x[..., 3]
            dV = (u[..., 0] + p[nk.G_NA] * m**3 * h * (p[nk.E_NA] - V) + p[nk.G_K] * n**4 * (p[nk.E_K] - V)
                  + p[nk.G_L] * (p[nk.E_L] - V)) / p[nk.C]  # fmt: skip
            j = nk.GATE0 + 4 * jnp.arange(3)
            th = jnp.tanh((V[..., None] - p[j]) / p[j + 1])
            dz = (0.5 * (1.0 + th) - gates) / (p[j + 2] + p[j + 3] * (1.0 - th * th))
            return jnp.concatenate([dV[..., None], dz], axis=-1)

        return nakl
    raise NotImplementedError(f"no JAX vector field for the model {model_name!r}")


def jax_potential(problem):
    """U(z) = A0(X, p) for z = {"x": X, "p": p} in jax.numpy (float64): the same target
    as depi's (its per-component weights, known inputs, Gaussian or Lorentzian
    measurement term), +inf outside the parameters' bounds (a uniform prior)."""
    import jax.numpy as jnp

    t = problem.target
    F = jax_vector_field(problem.model.name)
    y, mask = jnp.asarray(np.nan_to_num(problem.y0)), jnp.asarray(problem.obs.mask)
    Rm, wf, Rf, hdt = jnp.asarray(t.Rm), jnp.asarray(t.wf), float(t.Rf), float(t.hdt)
    u = jnp.asarray(t.u)
    lo, hi = jnp.asarray(problem.lo), jnp.asarray(problem.hi)
    lorentzian = problem.measurement == "lorentzian"

    def potential(z):
        X, p = z["x"], z["p"]
        r2 = (y - X) ** 2
        site = 4.0 * jnp.log1p(0.5 * Rm * r2) if lorentzian else 0.5 * Rm * r2
        meas = jnp.sum(jnp.where(mask, site, 0.0))
        Fx = F(X, p, u)
        g = X[1:] - X[:-1] - hdt * (Fx[1:] + Fx[:-1])
        a0 = meas + 0.5 * Rf * jnp.sum(wf * g**2)
        return jnp.where(jnp.all((p > lo) & (p < hi)), a0, jnp.inf)

    return potential


def run_nuts(problem, start, warmup, draws, seed=0, dense=False, compile_first=True):
    """NumPyro NUTS at its defaults from ``start``; see the module docstring for the timing."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpyro
    from numpyro.infer import MCMC, NUTS

    numpyro.enable_x64()
    compiles = [0, 0.0]

    def count(event, duration, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles[0] += 1
            compiles[1] += duration

    jax.monitoring.register_event_duration_secs_listener(count)

    potential = jax_potential(problem)
    z0 = {"x": jax.numpy.asarray(start[0], dtype=jax.numpy.float64),
          "p": jax.numpy.asarray(start[1], dtype=jax.numpy.float64)}  # fmt: skip
    # The same potential as depi's: the value at the start point, and value and gradient
    # at the start with its path moved by 1e-3 of each component's spread. (At a minimum
    # the gradient is a sum of large terms that cancel to about 0; on nakl, Rf = 1e8,
    # the two sums' rounding differed by 1e-7 of the largest component, 0.15, while at the
    # moved point they agree to 4e-14 of it.)
    a_start = problem.action(*start)
    assert abs(float(potential(z0)) - a_start) <= 1e-9 * abs(a_start), (float(potential(z0)), a_start)
    path1 = start[0] + 1e-3 * start[0].std(axis=0) * np.random.default_rng(0).standard_normal(start[0].shape)
    u, grad = jax.value_and_grad(potential)({"x": jax.numpy.asarray(path1), "p": z0["p"]})
    a1, g_path, g_params = problem.gradient(path1, start[1])
    assert abs(float(u) - a1) <= 1e-9 * abs(a1), (float(u), a1)
    scale = max(np.max(np.abs(g_path)), np.max(np.abs(g_params)))
    assert np.max(np.abs(np.asarray(grad["x"]) - g_path)) <= 1e-9 * scale
    assert np.max(np.abs(np.asarray(grad["p"]) - g_params)) <= 1e-9 * scale

    mcmc = MCMC(NUTS(potential_fn=potential, dense_mass=dense), num_warmup=warmup, num_samples=draws, num_chains=1)
    key_warmup, key_run = jax.random.split(jax.random.PRNGKey(seed))
    fields = ("num_steps", "diverging", "accept_prob")

    def chain():
        mcmc.warmup(key_warmup, init_params=z0, extra_fields=("num_steps",), collect_warmup=True)
        warm_steps = int(np.asarray(mcmc.get_extra_fields()["num_steps"]).sum())
        mcmc.run(key_run, extra_fields=fields)
        jax.block_until_ready(mcmc.get_samples())
        return warm_steps

    if compile_first:
        t0 = time.perf_counter()
        chain()  # compiles
        compile_run = time.perf_counter() - t0
    else:
        compile_run = None
    n0, c_sec0 = compiles
    t0, c0 = time.perf_counter(), time.process_time()
    warm_steps = chain()
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    timed_compiles = compiles[0] - n0
    if not compile_first:  # compilation inside the timed run: its compile events subtracted
        seconds -= compiles[1] - c_sec0
        cpu -= compiles[1] - c_sec0
    samples, extra = mcmc.get_samples(), mcmc.get_extra_fields()
    steps = np.asarray(extra["num_steps"])
    return {"path": np.asarray(samples["x"]), "params": np.asarray(samples["p"]), "seconds": seconds, "cpu": cpu,
            "leapfrog": warm_steps + int(steps.sum()), "warmup_leapfrog": warm_steps,
            "steps_per_draw": float(steps.mean()), "accept": float(np.asarray(extra["accept_prob"]).mean()),
            "divergences": int(np.asarray(extra["diverging"]).sum()), "compile_run_seconds": compile_run,
            "timed_compiles": timed_compiles}  # fmt: skip


def row(stats, seconds, cpu, steps, step_seconds=None, **extra):
    """One sampler's figures: ESS/s of the worst parameter and of the worst path value, and
    microseconds per step: ``step_seconds`` (default: all the ``seconds``) over ``steps``."""
    ess, K = stats["ess"], stats["K"]
    return {"ess_per_s_params": float(ess[-K:].min() / seconds), "ess_per_s_worst": float(ess[:-K].min() / seconds),
            "us_per_leapfrog": 1e6 * (seconds if step_seconds is None else step_seconds) / steps, "ess_params": float(ess[-K:].min()),
            "ess_worst": float(ess[:-K].min()), "seconds": float(seconds), "cpu_seconds": float(cpu),
            **extra}  # fmt: skip


#: --experiment: the posterior's config. Each is sampled from the lowest of its seeding
#: relaxations, except nakl, whose seeding does not yet reach the right basin (README):
#: there every sampler starts from the minimum relaxed from the truth.
EXPERIMENTS = {"paper": "config.yaml", "prediction": "prediction.yaml", "lorentzian": "lorentzian.yaml",
               "nakl": "nakl.yaml"}  # fmt: skip


def default_kernel(cfg) -> SamplerSettings:
    """depi's default sampling for this posterior: the config's own gradient-kernel
    settings, or config.yaml's (HMC) where the config runs the paper's protocol."""
    own = cfg.sampler
    base = own if own.kernel in ("hmc", "mala") else config.load(ROOT / "config" / "config.yaml").sampler
    return SamplerSettings(**{**vars(base), "kernel": "hmc", "burnin": "paper", "anneal_sweeps": 0,
                              "settle_sweeps": 0, "thin": 1, "trace_stride": 100})  # fmt: skip


def experiment(name):
    """(config, twin data, problem) of :data:`EXPERIMENTS` ``name``, as the workflow runs
    it: its file over config/config.yaml."""
    cfg = config.from_dict(overlaid(ROOT / "config/config.yaml", [ROOT / "config" / EXPERIMENTS[name]]))
    data = twin_data(cfg, m_pred=0)
    return cfg, data, make_problem(cfg, data)


def start_point(name, cfg, problem, data):
    """(path, params) every sampler starts from (see :data:`EXPERIMENTS`)."""
    if name == "nakl":
        from depi.relax import relax

        r = relax(problem, data.truth[: problem.m + 1].copy(), np.asarray(data.params, dtype=float), method="gn",
                  gtol=float(cfg.sampler.relax_gtol))  # fmt: skip
        return r.path, r.params
    return seed_by_relaxation(problem, cfg.sampler, np.random.default_rng(0))[:2]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--experiment", choices=sorted(EXPERIMENTS), default="paper")
    ap.add_argument("--scale", type=float, default=1.0, help="run lengths relative to the defaults")
    ap.add_argument("--no-nuts", action="store_true", help="skip both NUTS rows")
    ap.add_argument("--no-dense", action="store_true", help="skip NUTS with dense_mass=True")
    ap.add_argument("--dense-warmup", type=int, default=1000, help="warm-up of NUTS with dense_mass=True")
    ap.add_argument("--dense-draws", type=int, default=4000, help="draws of NUTS with dense_mass=True")
    ap.add_argument("--dense-only", action="store_true", help="only depi's kernel and NUTS with dense_mass=True")
    ap.add_argument("--other-integrator", action="store_true",
                    help="also depi's kernel with the other hmc_integrator (leapfrog or split), row hmc_<it>")
    ap.add_argument("--kernels", nargs="+", choices=("hmc", "blocks"), default=["hmc"],
                    help="depi's gradient kernels to run, each with the same HMC settings (hmc: the default kernel; "
                         "blocks: kernel blocks, opt-in), a row each")
    ap.add_argument("--z", type=float, default=4.5)
    args = ap.parse_args(argv)
    print(f"experiment {args.experiment}; load average at start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}",
          flush=True)  # fmt: skip

    cfg, data, problem = experiment(args.experiment)
    t0 = time.perf_counter()
    start = start_point(args.experiment, cfg, problem, data)
    print(f"start: A0 = {problem.action(*start):.2f}, params {np.round(start[1], 3).tolist()} "
          f"({time.perf_counter() - t0:.1f} s)", flush=True)  # fmt: skip

    sc = args.scale
    results, stats = {}, {}
    paper = args.experiment == "paper" and not args.dense_only
    if paper:
        met = SamplerSettings(kernel="metropolis", burnin="paper", anneal_sweeps=0, settle_sweeps=int(20_000 * sc),
                              thin=50, trace_stride=100)  # fmt: skip
        record = int(800_000 * sc)
        stats["metropolis"], sec, cpu, acc, _ = run_depi(problem, met, start, record)
        results["metropolis"] = row(stats["metropolis"], sec, cpu, met.burnin_sweeps + record, accept=acc,
                                    sweeps=met.burnin_sweeps + record, step="sweep")  # fmt: skip
        print("metropolis", json.dumps(results["metropolis"]), flush=True)

    # From the start directly: no Metropolis sweeps, the kernel's warm-up (mass matrix, step) only.
    hmc_settings = default_kernel(cfg)
    variants = [(k, dataclasses.replace(hmc_settings, kernel=k)) for k in dict.fromkeys(args.kernels)]
    if args.other_integrator:
        other = "leapfrog" if hmc_settings.hmc_integrator == "split" else "split"
        variants.append((f"hmc_{other}", dataclasses.replace(hmc_settings, hmc_integrator=other)))
    per = None
    for name, settings in variants:
        record = int(20_000 * sc)
        stats[name], sec, cpu, acc, state = run_depi(problem, settings, start, record)
        n_trans = settings.burnin_sweeps + record
        # With an integration time the count follows the adapted step (hmc_trajectory), fixed
        # while recording; per step: the recording's seconds over its steps (the warm-up's
        # count varies with its adapting step: on nakl its first half takes about 120 steps
        # per transition, not 16). A sweep of kernel blocks: its blocks' leapfrog steps (each
        # step over all blocks, a whole window's gradients and solves) plus its parameters' move
        # (blocks.PARAM_LEAPFROG whole-window gradients).
        adapted = float(state.kernels[settings.kernel].step[0])
        steps = hmc.leapfrog_steps(settings.hmc_leapfrog, settings.hmc_trajectory, adapted)
        extra = {}
        if settings.kernel == "blocks":
            extra = {"block_leapfrog": steps, "param_step": float(state.kernels["blocks"].pstep[0]),
                     "blocks_rows": settings.blocks_rows}
            steps += blocks.PARAM_LEAPFROG
        results[name] = row(stats[name], sec, cpu, record * steps, step_seconds=stats[name]["record_seconds"],
                            accept=acc, transitions=n_trans, leapfrog_per_transition=steps,
                            integrator=settings.hmc_integrator, adapted_step=adapted, step="leapfrog",
                            divergent=stats[name]["divergent"], **extra)  # fmt: skip
        print(name, json.dumps(results[name]), flush=True)
        if name == "hmc" or per is None:
            per = steps

    if paper:
        # MALA: HMC's settings with one leapfrog step per transition, as many gradients as HMC.
        # (per: HMC's leapfrog steps per recorded transition, its integration time's count.)
        mala_settings = SamplerSettings(**{**vars(hmc_settings), "kernel": "mala", "thin": per})
        record = int(20_000 * sc) * per
        stats["mala"], sec, cpu, acc, _ = run_depi(problem, mala_settings, start, record)
        n_trans = mala_settings.burnin_sweeps + record
        results["mala"] = row(stats["mala"], sec, cpu, n_trans, accept=acc, transitions=n_trans,
                              leapfrog_per_transition=1, step="leapfrog")  # fmt: skip
        print("mala", json.dumps(results["mala"]), flush=True)

    if not args.no_nuts:
        try:
            import jax  # noqa: F401
            import numpyro  # noqa: F401
        except ImportError as exc:
            print(f"nuts: skipped, NumPyro not importable ({exc})")
        else:
            runs = [] if args.dense_only else [("nuts", False, 500, int(4_000 * sc))]
            if not args.no_dense:
                runs.append(("nuts_dense", True, args.dense_warmup, args.dense_draws))
            for name, dense, warmup, draws in runs:
                # Dense, and the neuron's slow posterior: one run, its compile events subtracted
                # (running it twice would double hours).
                once = dense or args.experiment == "nakl"
                r = run_nuts(problem, start, warmup=warmup, draws=draws, dense=dense, compile_first=not once)
                stats[name] = ess_and_mcse(r["path"], r["params"])
                results[name] = row(stats[name], r["seconds"], r["cpu"], r["leapfrog"], accept=r["accept"],
                                    leapfrog=r["leapfrog"], warmup=warmup, warmup_leapfrog=r["warmup_leapfrog"],
                                    steps_per_draw=r["steps_per_draw"], divergences=r["divergences"],
                                    compile_run_seconds=r["compile_run_seconds"],
                                    timed_compiles=r["timed_compiles"], dense_mass=dense,
                                    step="leapfrog")  # fmt: skip
                print(name, json.dumps(results[name]), flush=True)
                if r["timed_compiles"]:
                    print(f"WARNING: {r['timed_compiles']} XLA compilations inside the timed {name} run", flush=True)
                for mine, _ in variants:
                    h = results[mine]
                    print(f"ratios {mine}/{name}", json.dumps({
                        "ess_per_s_params": h["ess_per_s_params"] / results[name]["ess_per_s_params"],
                        "ess_per_s_worst": h["ess_per_s_worst"] / results[name]["ess_per_s_worst"],
                        "us_per_leapfrog": h["us_per_leapfrog"] / results[name]["us_per_leapfrog"],
                    }), flush=True)  # fmt: skip
    print(f"load average at end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}", flush=True)

    status = 0
    for mine, _ in variants if paper else ():
        s_hmc, s_met = stats[mine], stats["metropolis"]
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
        print(f"agreement {mine}", json.dumps(agreement))
        status = status or int(not agree)
    keep = ("ess_per_s_params", "ess_per_s_worst", "us_per_leapfrog")
    print(json.dumps({"experiment": args.experiment, **{k: {f: v[f] for f in keep} for k, v in results.items()}}))
    return status


if __name__ == "__main__":
    sys.exit(main())
