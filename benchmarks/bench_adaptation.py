"""The warm-up's step adaptation, windows against dual averaging (``hmc_adaptation``): one
chain of a config in process (``init_state`` + ``sample``, the workflow's seed and seeding
for that chain), both rules from the same seeded start, with the mass matrix at the
minimum and remade from warm-up states; the adapted step and the recorded acceptance of
each. ``--tiny-lorentzian``: the chunked-run test's heavy-tailed posterior instead
(tests/test_chunks.py: Lorenz96 D = 8, m = 12, Lorentzian, 450 warm-up transitions), HMC
with 8 steps and MALA.

    python benchmarks/bench_adaptation.py [--config config/config.yaml] [--chain 0]
        [--warmup 1000] [--record 4000] [--metric-states 0 20]
    python benchmarks/bench_adaptation.py --tiny-lorentzian

Prints one line per run, then one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from depi.config import load  # noqa: E402
from depi.experiment import chain_seed, experiment_data, make_problem  # noqa: E402
from depi.sampler import SamplerSettings, init_state, sample  # noqa: E402

RULES = ("windows", "dual-averaging")


def run(problem, settings, seed, record: int) -> dict:
    t0 = time.perf_counter()
    state = init_state(problem, settings, seed)
    sample(problem, settings, state, settings.burnin_sweeps)
    trace = sample(problem, settings, state, record)
    return {"step": float(state.kernels[settings.kernel].step[0]),
            "recorded_acceptance": float(np.nanmean(trace.accept[:, 2])),
            "target": float(settings.hmc_target_accept), "seconds": time.perf_counter() - t0}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(ROOT / "config/config.yaml"))
    ap.add_argument("--chain", type=int, default=0)
    ap.add_argument("--warmup", type=int, default=None, help="hmc_warmup (default: the config's)")
    ap.add_argument("--record", type=int, default=4000)
    ap.add_argument("--metric-states", type=int, nargs="+", default=[0, 20])
    ap.add_argument("--tiny-lorentzian", action="store_true")
    args = ap.parse_args()
    rows = []
    if args.tiny_lorentzian:
        from conftest import random_problem

        problem = random_problem("lorenz96", 8, 12, 21, measurement="lorentzian")
        for kernel in ("hmc", "mala"):
            for rule in RULES:
                s = SamplerSettings(adapt_every=25, thin=7, end_stride=3, trace_stride=11, hmc_adapt_every=10,
                                    kernel=kernel, burnin="relax", relax_starts=2, relax_ladder=3,
                                    relax_transitions=5, hmc_warmup=450, hmc_adaptation=rule)  # fmt: skip
                rows.append({"posterior": "tiny-lorentzian", "kernel": kernel, "metric_states": 0, "rule": rule,
                             **run(problem, s, 99, 550)})  # fmt: skip
                print(json.dumps(rows[-1]), flush=True)
    else:
        cfg = load(args.config)
        problem = make_problem(cfg, experiment_data(cfg))
        for n in args.metric_states:
            for rule in RULES:
                s = dataclasses.replace(cfg.sampler, hmc_adaptation=rule, hmc_metric_states=n)
                if args.warmup is not None:
                    s = dataclasses.replace(s, hmc_warmup=args.warmup)
                rows.append({"posterior": f"{cfg.experiment} chain {args.chain}", "kernel": s.kernel,
                             "metric_states": n, "rule": rule,
                             **run(problem, s, chain_seed(cfg, args.chain), args.record)})  # fmt: skip
                print(json.dumps(rows[-1]), flush=True)
    print(json.dumps({"runs": rows}))


if __name__ == "__main__":
    main()
