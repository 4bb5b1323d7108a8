"""Effective samples per second: single-site Metropolis, HMC and NumPyro's NUTS on one
posterior, from one starting path, in one run; and whether the two depi kernels agree.

The posterior is the default experiment's (``config/config.yaml``: Lorenz96, D = 20,
m = 80, its twin data). Every sampler starts from the same path: the lowest of the
relaxations the default burn-in performs (the right basin). Each one's time includes
its warm-up / adaptation at beta = 1 and excludes one-time compilation (depi's kernels
are run once on a copy first; NUTS is compiled ahead of time, see nuts_reference.py).
ESS (arviz, bulk) is of f and of the worst path value x_a(n) over one long chain each.

Agreement: on this posterior the conditional means and RMS of every x_a(n) and f from
Metropolis and HMC must agree within Monte Carlo error: |difference| / sqrt(MCSE_1^2 +
MCSE_2^2) below ``--z`` (default 4.5: with 1,621 values, a false alarm about 1% of the
time) for all values. The script exits with status 1 when they do not.

    python benchmarks/bench_ess.py [--scale 1.0] [--no-nuts]

Needs NumPyro for the NUTS row (``pip install -e '.[bench]'``). The last line is one JSON
object: each sampler -> {"ess_per_s_f", "ess_per_s_worst", ...}, and "default" for the
kernel config/config.yaml uses; the agreement is the line before it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import arviz as az
import numpy as np

from depi import config
from depi.burnin import seed_by_relaxation
from depi.pipeline import make_problem
from depi.sampler import SamplerSettings, init_state, sample
from depi.twin import make_twin
from depi.models import get_model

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
    sample(problem, settings, warm, min(settings.burnin_sweeps + 2, settings.burnin_sweeps + record))  # compile
    t0 = time.perf_counter()
    trace = sample(problem, settings, state, settings.burnin_sweeps + record)
    seconds = time.perf_counter() - t0
    stats = ess_and_mcse(trace.samples_path, trace.samples_params[:, 0])
    rec = trace.trace_sweep >= settings.burnin_sweeps
    return stats, seconds, float(np.nanmean(trace.accept[rec, 0]))


def row(stats, seconds, **extra):
    ess = stats["ess"]
    return {"ess_per_s_f": float(ess[-1] / seconds), "ess_per_s_worst": float(ess[:-1].min() / seconds),
            "ess_f": float(ess[-1]), "ess_worst": float(ess[:-1].min()), "seconds": float(seconds), **extra}  # fmt: skip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scale", type=float, default=1.0, help="run lengths relative to the defaults")
    ap.add_argument("--no-nuts", action="store_true")
    ap.add_argument("--z", type=float, default=4.5)
    args = ap.parse_args(argv)

    cfg = config.load(ROOT / "config" / "config.yaml")
    t = cfg.twin
    model = get_model(cfg.model.name)
    data = make_twin(model, cfg.model.D, [t.params[n] for n in model.param_names], dt=t.dt, m=t.m, m_pred=0,
                     spinup_steps=t.spinup_steps, sigma=t.sigma, observed=t.observed, obs_stride=t.obs_stride,
                     seed=t.seed)  # fmt: skip
    problem = make_problem(cfg, data)
    start = seed_by_relaxation(problem, cfg.sampler, np.random.default_rng(0))[:2]
    print(f"start: relaxed path, A0 = {problem.action(*start):.2f}, f = {start[1][0]:.3f}", flush=True)

    sc = args.scale
    results = {}
    met = SamplerSettings(kernel="metropolis", burnin="paper", anneal_sweeps=0, settle_sweeps=int(20_000 * sc),
                          thin=50, trace_stride=100)  # fmt: skip
    s_met, sec, acc = run_depi(problem, met, start, int(800_000 * sc))
    results["metropolis"] = row(s_met, sec, accept=acc)
    print("metropolis", results["metropolis"], flush=True)

    # From the start directly: no Metropolis sweeps, HMC warm-up (preconditioner, step) only.
    hmc_settings = SamplerSettings(**{**vars(cfg.sampler), "kernel": "hmc", "burnin": "paper", "anneal_sweeps": 0,
                                      "settle_sweeps": 0, "thin": 1, "trace_stride": 100})  # fmt: skip
    s_hmc, sec, acc = run_depi(problem, hmc_settings, start, int(20_000 * sc))
    results["hmc"] = row(s_hmc, sec, accept=acc, leapfrog=hmc_settings.hmc_leapfrog)
    print("hmc", results["hmc"], flush=True)

    if not args.no_nuts:
        try:
            sys.path.insert(0, str(ROOT / "benchmarks"))
            from nuts_reference import run_nuts
        except ImportError as exc:
            print(f"nuts: skipped, NumPyro not importable ({exc})")
        else:
            r = run_nuts(problem.y0, problem.obs.mask, problem.dt, problem.Rm, problem.Rf, problem.lo[0],
                         problem.hi[0], start[0], start[1][0], warmup=500, draws=int(4_000 * sc))  # fmt: skip
            s_nuts = ess_and_mcse(r["path"], r["f"])
            results["nuts"] = row(s_nuts, r["seconds"], accept=r["accept"], steps_per_draw=r["steps_per_draw"],
                                  compile_seconds=r["compile_seconds"], divergences=r["divergences"])  # fmt: skip
            print("nuts", results["nuts"], flush=True)

    results["default"] = dict(results[cfg.sampler.kernel], kernel=cfg.sampler.kernel)
    if "nuts" in results:
        for key in ("ess_per_s_f", "ess_per_s_worst"):
            results["default"][f"{key}_vs_nuts"] = results["default"][key] / results["nuts"][key]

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
    print(json.dumps(results))  # the last line: sampler -> figures, nothing else
    return 0 if agree else 1


if __name__ == "__main__":
    sys.exit(main())
