"""Where the window runs past the data, the recorded acceptance against the step: one
chain of ``config/prediction.yaml`` (the workflow's seed and seeding for it, the default
warm-up), then ``--record`` transitions at each fixed step ``--steps`` (multiples of
``hmc_step``), the leapfrog count ceil(hmc_trajectory / eps0) at each.

The tail kernel's Metropolis test adds the change of the tail's log-Jacobian L, which
over a trajectory of fixed length does not shrink with the step, so the acceptance
saturates below 1 as the step falls (README: The step past the data). Prints one line
per step, then one JSON object with every figure.

    python benchmarks/bench_tail_step.py [--config config/prediction.yaml] [--chain 1]
        [--record 300] [--steps 1.5 0.75 0.3 0.1 0.03]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from depi import config
from depi.experiment import chain_seed, experiment_data, make_problem
from depi.guard import overlaid
from depi.sampler import init_state, sample

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(ROOT / "config/prediction.yaml"))
    ap.add_argument("--chain", type=int, default=1)
    ap.add_argument("--record", type=int, default=300)
    ap.add_argument("--steps", type=float, nargs="+", default=[1.5, 0.75, 0.3, 0.1, 0.03])
    args = ap.parse_args()
    cfg = config.from_dict(overlaid(ROOT / "config/config.yaml", [args.config]))
    problem = make_problem(cfg, experiment_data(cfg))
    s = cfg.sampler
    state = init_state(problem, s, chain_seed(cfg, args.chain))
    sample(problem, s, state, s.burnin_sweeps)
    step = state.kernels[s.kernel].step
    rows = [{"step_x_hmc_step": float(step[0]) / s.hmc_step, "adapted": True}]
    print(json.dumps(rows[-1]), flush=True)
    for x in args.steps:
        step[0] = x * s.hmc_step
        t0 = time.perf_counter()
        trace = sample(problem, s, state, args.record)
        rows.append({"step_x_hmc_step": x, "recorded_acceptance": float(np.nanmean(trace.accept[:, 2])),
                     "seconds": time.perf_counter() - t0})  # fmt: skip
        print(json.dumps(rows[-1]), flush=True)
    print(json.dumps({"config": args.config, "chain": args.chain, "record": args.record, "rows": rows}))


if __name__ == "__main__":
    main()
