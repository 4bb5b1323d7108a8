"""How often one seeding relaxation reaches the lowest minimum of A0, by method.

For the default experiment's setting (config/config.yaml) on several twin data sets,
``--starts`` relaxations from random paths per method:

  annealed-hmc   the default burn-in: beta 0.01 -> 1 in 20 steps, 50 HMC transitions at
                 each, then L-BFGS-B (``relax_transitions: 50``)
  ladder         the same ladder with a deterministic L-BFGS-B relaxation at each step
                 (``relax_ladder: 6, relax_transitions: 0``)

and prints, per data set and method, the fraction of starts ending within 1 of the
lowest A0 any method found, the unobserved RMSE (vs the truth) of each method's lowest
minimum, and seconds per relaxation. A chain seeded from ``relax_starts`` relaxations
misses the lowest minimum with probability about (1 - fraction) ^ relax_starts.

    python benchmarks/bench_seeding.py [--seeds 1,2,...,10,2026] [--starts 8]

The last line is one JSON object with the same figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from depi import config
from depi.burnin import seed_by_relaxation
from depi.experiment import make_problem, twin_data

ROOT = Path(__file__).resolve().parents[1]
METHODS = {
    "annealed-hmc": {"relax_ladder": 20, "relax_transitions": 50},
    "ladder": {"relax_ladder": 6, "relax_transitions": 0},
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="1,2,3,4,5,6,7,8,9,10,2026")
    ap.add_argument("--starts", type=int, default=8)
    args = ap.parse_args(argv)
    cfg = config.load(ROOT / "config" / "config.yaml")
    out = {}
    for seed in [int(s) for s in args.seeds.split(",")]:
        data = twin_data(cfg, m_pred=0, seed=seed)
        problem = make_problem(cfg, data)
        found = {}
        for name, change in METHODS.items():
            settings = dataclasses.replace(cfg.sampler, relax_starts=args.starts, **change)
            t0 = time.perf_counter()
            path, _, actions = seed_by_relaxation(problem, settings, np.random.default_rng([seed, 1]))
            seconds = (time.perf_counter() - t0) / args.starts
            err = path - data.truth[: problem.m + 1]
            found[name] = (actions, float(np.sqrt(np.mean(err[:, ~problem.observed] ** 2))), seconds)
        lowest = min(a.min() for a, _, _ in found.values())
        out[seed] = {name: {"fraction_at_lowest": float(np.mean(a < lowest + 1.0)), "lowest_action": float(a.min()),
                            "rmse_unobserved_of_lowest": e, "seconds_per_relaxation": s}
                     for name, (a, e, s) in found.items()}  # fmt: skip
        print(f"seed {seed}: lowest A0 {lowest:.2f}; "
              + "; ".join(f"{n} {r['fraction_at_lowest']:.2f} (RMSE {r['rmse_unobserved_of_lowest']:.2f}, "
                          f"{r['seconds_per_relaxation']:.2f} s)" for n, r in out[seed].items()), flush=True)  # fmt: skip
    print(json.dumps(out))


if __name__ == "__main__":
    main()
