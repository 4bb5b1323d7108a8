"""Divergent transitions and cost of depi's HMC variants on one posterior: for each
variant (settings over the experiment's default kernel) and chain seed, one chain from
the same start as ``bench_ess.py`` (warm-up, then ``--record`` transitions, every one
kept), its divergent transitions (energy error above 1,000), adapted step, leapfrog or
split steps per transition, recorded acceptance, and ESS per CPU second of f and of the
worst path value (CPU seconds of warm-up and recording, compilation excluded).

    python benchmarks/bench_divergences.py --experiment paper --seeds 0,1,2,3 \\
        --variant leapfrog: --variant split:hmc_integrator=split \\
        --variant split-averaged:hmc_integrator=split,hmc_metric_states=20

The last line is one JSON object: per variant, the divergences summed over the seeds and
the mean ESS per CPU second of f and of the worst path value.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_ess  # noqa: E402

from depi.kernels import hmc  # noqa: E402


def variant(text: str) -> tuple[str, dict]:
    """``name:key=value,key=value`` (values: int, float or text) -> (name, settings)."""
    name, _, rest = text.partition(":")
    over = {}
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        for kind in (int, float):
            try:
                value = kind(value)
                break
            except ValueError:
                continue
        over[key] = value
    return name, over


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--experiment", choices=sorted(bench_ess.EXPERIMENTS), default="paper")
    ap.add_argument("--variant", action="append", type=variant, required=True, help="name:key=value,...")
    ap.add_argument("--seeds", default="0,1,2,3")
    ap.add_argument("--record", type=int, default=20_000)
    args = ap.parse_args(argv)
    cfg, data, problem = bench_ess.experiment(args.experiment)
    start = bench_ess.start_point(args.experiment, cfg, problem, data)
    print(f"{args.experiment}: start A0 = {problem.action(*start):.2f}", flush=True)
    base = bench_ess.default_kernel(cfg)
    summary = {}
    for name, over in args.variant:
        settings = dataclasses.replace(base, **over)
        rows = []
        for seed in (int(s) for s in args.seeds.split(",")):
            stats, _, cpu, acc, state = bench_ess.run_depi(problem, settings, start, args.record, seed=seed)
            step = float(state.kernels["hmc"].step[0])
            ess, K = stats["ess"], stats["K"]
            r = {"variant": name, "seed": seed, "divergent": stats["divergent"], "transitions": args.record,
                 "step": step, "steps": hmc.leapfrog_steps(settings.hmc_leapfrog, settings.hmc_trajectory, step),
                 "accept": acc, "ess_f": float(ess[-K:].min()), "ess_worst": float(ess[:-K].min()),
                 "cpu_seconds": cpu, "ess_per_cpu_s_f": float(ess[-K:].min() / cpu),
                 "ess_per_cpu_s_worst": float(ess[:-K].min() / cpu)}  # fmt: skip
            print(json.dumps(r), flush=True)
            rows.append(r)
        summary[name] = {"settings": over, "divergent": sum(r["divergent"] for r in rows),
                         "transitions": sum(r["transitions"] for r in rows),
                         "ess_per_cpu_s_f": float(np.mean([r["ess_per_cpu_s_f"] for r in rows])),
                         "ess_per_cpu_s_worst": float(np.mean([r["ess_per_cpu_s_worst"] for r in rows]))}  # fmt: skip
    print(json.dumps({"experiment": args.experiment, **summary}))


if __name__ == "__main__":
    main()
