"""Whether the seeding reaches the truth's basin at large D, with and without the splice.

On the scaling benchmark's Lorenz96 twin at ``--D`` x ``--m`` (``bench_scaling.cell_config``:
config.yaml's settings, components a with a % 5 in {0, 3} observed), for each twin seed
in ``--seeds``: one chain's seeding (:func:`depi.burnin.seed_by_relaxation`, ``--starts``
relaxations, ``--transitions`` tempered HMC transitions per rung, 0 for the
deterministic L-BFGS-B ladder), with ``relax_splice: --splice``. Printed per seed: every
relaxation's final A0, the splice's, the minimum relaxed from the truth (L-BFGS-B from
the true path and parameters), the chain's start (its A0, f, unobserved RMSE against the
truth, largest distance from the truth's minimum), and the seconds.

    python benchmarks/bench_splice.py [--D 200] [--m 80] [--starts 4] [--transitions 0]
                                      [--splice 20] [--seeds 1,2]

A start counts as in the truth's basin when its A0 is within 1e-6 relatively of the
truth's minimum's, or lower. The last line of output is one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_scaling import cell_config  # noqa: E402

from depi.burnin import Seeding, seed_by_relaxation  # noqa: E402
from depi.experiment import make_problem, twin_data  # noqa: E402
from depi.relax import relax  # noqa: E402


def run_seed(D: int, m: int, seed: int, starts: int, transitions: int, width: int) -> dict:
    cfg = cell_config(D, m)
    data = twin_data(cfg, m_pred=0, seed=seed)
    problem = make_problem(cfg, data)
    truth = data.truth[: m + 1]
    unobserved = ~problem.obs.mask.any(axis=0)
    ref = relax(problem, truth.copy(), np.asarray(data.params, dtype=float), method="lbfgs",
                gtol=float(cfg.sampler.relax_gtol))  # fmt: skip
    settings = dataclasses.replace(cfg.sampler, relax_starts=starts, relax_transitions=transitions, relax_splice=width)
    kept = Seeding.allocate(problem, settings)
    t0 = time.perf_counter()
    path, params, actions = seed_by_relaxation(problem, settings, np.random.default_rng(seed), kept)
    seconds = time.perf_counter() - t0
    a0 = problem.action(path, params)
    out = {
        "D": D, "m": m, "twin_seed": seed, "starts": starts, "transitions": transitions, "splice_width": width,
        "relaxations": [round(float(a), 2) for a in actions[:starts]],
        "spliced": round(float(actions[starts]), 2) if len(actions) > starts else None,
        "truth_minimum": round(ref.action, 2), "start_action": round(a0, 2),
        "start_is_splice": kept.winner == kept.splice >= 0,
        "in_truth_basin": bool(a0 <= ref.action * (1 + 1e-6)),
        "best_relaxation_in_truth_basin": bool(min(actions[:starts]) <= ref.action * (1 + 1e-6)),
        "f": float(params[0]), "f_truth_minimum": float(ref.params[0]),
        "unobserved_rmse": float(np.sqrt(((path - truth)[:, unobserved] ** 2).mean())),
        "unobserved_rmse_truth_minimum": float(np.sqrt(((ref.path - truth)[:, unobserved] ** 2).mean())),
        "max_distance_to_truth_minimum": float(np.abs(path - ref.path).max()),
        "seconds": seconds,
    }  # fmt: skip
    print("seed", json.dumps(out), flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--D", type=int, default=200)
    ap.add_argument("--m", type=int, default=80)
    ap.add_argument("--starts", type=int, default=4)
    ap.add_argument("--transitions", type=int, default=0, help="tempered HMC transitions per rung (0: L-BFGS-B)")
    ap.add_argument("--splice", type=int, default=20, help="relax_splice (0: off)")
    ap.add_argument("--seeds", default="1,2")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    rows = [run_seed(args.D, args.m, int(s), args.starts, args.transitions, args.splice) for s in args.seeds.split(",")]
    summary = {"cells": rows, "in_truth_basin": sum(r["in_truth_basin"] for r in rows),
               "best_relaxation_in_truth_basin": sum(r["best_relaxation_in_truth_basin"] for r in rows),
               "seeds": len(rows)}  # fmt: skip
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
