"""The neuron model's seeding from a data-driven start: does an annealed relaxation from
a start whose observed voltage is the data reach the minimum nearest the truth?

Each start: V = the observations; the gates integrated by RK4 with V reset to the
observation at every step (so they follow the data's voltage), from random gates at t = 0;
random parameters within bounds. Then damped Gauss-Newton converged at every rung of the
config's ladder (beta0 .. 1, ``relax_ladder`` rungs), and at beta = 1. Printed per rung
and per start, with the A0 of the minimum relaxed from the truth to compare.

    python benchmarks/bench_nakl_seeding.py [--m 400] [--starts 3] [--ladder 25]

The last line is one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from depi.config import from_dict
from depi.experiment import make_problem, twin_data
from depi.guard import overlaid
from depi.problem import known_inputs
from depi.relax import relax


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="config/nakl.yaml")
    ap.add_argument("--m", type=int, default=400)
    ap.add_argument("--starts", type=int, default=3)
    ap.add_argument("--ladder", type=int, default=None, help="rungs (default: the config's relax_ladder)")
    args = ap.parse_args()
    root = Path(__file__).resolve().parents[1]
    raw = overlaid(root / "config/config.yaml", [args.config])
    raw["twin"]["m"] = args.m
    cfg = from_dict(raw)
    data = twin_data(cfg)
    problem = make_problem(cfg, data)
    m, D = problem.m, problem.D
    near = relax(problem, data.truth[: m + 1], data.params, method="gn", gtol=0.1)
    out = {"m": m, "nearest_minimum_A0": near.action, "starts": []}
    print(f"minimum nearest the truth: A0 = {near.action:.1f}", flush=True)
    reads = problem.model.read_table(D)
    u = known_inputs(problem.model, data.inputs[: m + 1], m + 1)
    lo, hi = np.array([r[0] for r in problem.model.state_ranges]), np.array([r[1] for r in problem.model.state_ranges])
    betas = np.geomspace(cfg.sampler.beta0, 1.0, args.ladder or cfg.sampler.relax_ladder)
    rng = np.random.default_rng(7)
    y = problem.obs.y
    for r in range(args.starts):
        params = rng.uniform(problem.lo, problem.hi)
        path = np.zeros((m + 1, D))
        path[0] = rng.uniform(lo, hi)
        path[0, 0] = y[0, 0]
        step = np.empty((2, D))
        for n in range(m):
            problem.model.kernels.rk4_trajectory(path[n].copy(), params, u[n : n + 2], reads, problem.dt, 1, step)
            path[n + 1] = np.clip(step[1], lo, hi)
            path[n + 1, 0] = y[n + 1, 0]
        t0 = time.perf_counter()
        rungs = []
        for b in betas:
            rr = relax(problem, path, params, method="gn", gtol=0.1, beta=float(b))
            path, params = rr.path, rr.params
            rungs.append({"beta": float(b), "evaluations": rr.evaluations, "seconds": rr.seconds,
                          "A0": problem.action(path, params)})  # fmt: skip
            print(f"  start {r}, beta {b:.2e}: {rr.evaluations} evaluations, {rr.seconds:.1f} s, A0 {rungs[-1]['A0']:.4g}",
                  flush=True)  # fmt: skip
        rr = relax(problem, path, params, method="gn", gtol=0.1)
        rel = np.abs(rr.params - data.params) / np.abs(data.params)
        gates = np.sqrt(np.mean((rr.path[:, 1:] - data.truth[: m + 1, 1:]) ** 2, axis=0))
        res = {"A0": rr.action, "seconds": time.perf_counter() - t0, "max_relative_parameter_error": float(rel.max()),
               "gating_rmse": gates.round(4).tolist(), "rungs": rungs}  # fmt: skip
        out["starts"].append(res)
        print(f"start {r}: A0 {rr.action:.1f} in {res['seconds']:.0f} s; parameters off by up to {rel.max():.0%}; "
              f"gating RMSE {gates.round(3).tolist()}", flush=True)  # fmt: skip
    print(json.dumps(out))


if __name__ == "__main__":
    main()
