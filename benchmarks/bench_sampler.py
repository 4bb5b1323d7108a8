"""Throughput of the single-site Metropolis kernel on the paper's problem and larger D.

Runs the paper's schedule scaled down (anneal : settle : record = 2 : 1 : 12, as
200,000 : 100,000 : 1,200,000) on twin data for Lorenz96 with m = 80, K = 1, and prints
sweeps/s and single-site updates/s for D = 20, 40, 100, 200 (cost per sweep should grow
linearly in (m+1) D). Times exclude compilation (one warm-up call first). The last line
is one JSON object; its top-level keys are the D = 20 figures.

    python benchmarks/bench_sampler.py [--scale 0.01]
"""

import argparse
import json
import time

import numpy as np

from depi.config import TwinConfig
from depi.models import get_model
from depi.problem import Problem
from depi.sampler import SamplerSettings, init_state, sample
from depi.twin import make_twin


def observed_set(D):
    if D == 20:
        return (0, 3, 5, 8, 10, 13, 15, 18)
    return tuple(np.unique(np.round(np.linspace(0, D, int(round(0.4 * D)), endpoint=False)).astype(int)))


def bench(D, scale, m=80):
    model = get_model("lorenz96")
    paper = TwinConfig()
    twin = make_twin(model, D, [8.17], dt=paper.dt, m=m, m_pred=0, spinup_steps=paper.spinup_steps,
                     sigma=paper.sigma, observed=observed_set(D), obs_stride=paper.obs_stride, seed=1,
                     obs_until=None, x0=None, inputs=None)  # fmt: skip
    problem = Problem(model, twin.obs, Rm=8.0, Rf=100.0, measurement="gaussian")
    anneal, settle, record = (max(int(n * scale), 1) for n in (200_000, 100_000, 1_200_000))
    settings = SamplerSettings(anneal_sweeps=anneal, settle_sweeps=settle)
    state = init_state(problem, settings, 0)
    sample(problem, settings, state.copy(), 2)  # compile or load from cache
    total = anneal + settle + record
    t0 = time.perf_counter()
    sample(problem, settings, state, total)
    seconds = time.perf_counter() - t0
    sites = (m + 1) * D + model.K
    return {
        "D": D,
        "sweeps": total,
        "seconds": seconds,
        "sweeps_per_s": total / seconds,
        "site_updates_per_s": total * sites / seconds,
        "ns_per_site_update_per_sweep": seconds / total / sites * 1e9,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=0.01, help="fraction of the paper's sweeps for D = 20")
    args = ap.parse_args()
    rows = []
    for D in (20, 40, 100, 200):
        row = bench(D, args.scale * 20 / D)
        rows.append(row)
        print(
            f"D={D:4d}  sweeps={row['sweeps']:7d}  {row['seconds']:7.2f} s  "
            f"{row['sweeps_per_s']:9.0f} sweeps/s  {row['site_updates_per_s'] / 1e6:6.2f} M site updates/s  "
            f"{row['ns_per_site_update_per_sweep']:.1f} ns/site",
            flush=True,
        )
    first = rows[0]
    print(json.dumps({"sweeps_per_s": first["sweeps_per_s"], "site_updates_per_s": first["site_updates_per_s"],
                      "by_D": rows}))


if __name__ == "__main__":
    main()
