"""How the default kernel's cost per effective sample grows with the window length m and
the dimension D.

Lorenz96 twin data as in ``config/config.yaml`` (f = 8.17, dt = 0.05, noise 0.353, twin
seed 2026) at every D in ``--D`` (20, 40, 100, 200) and m in ``--m`` (80, 320, 1280), with
the same observed fraction and pattern: components a with a mod 5 in {0, 3} (the paper's
0, 3, 5, 8, ... for D = 20), at even n. For each cell:

- the start: the minimum of A0 relaxed by L-BFGS-B from the truth (the right basin);
- one chain of depi's default kernel (config.yaml's HMC settings: Gauss-Newton mass
  matrix at the start, integration time ``hmc_trajectory`` = 2.4, i.e. ceil(2.4 / eps0)
  leapfrog steps (``--leapfrog N``: N fixed steps instead, the kernel before the
  integration time; the Gaussian-split integrator, config.yaml's ``hmc_integrator``, or
  ``--integrator leapfrog``), the step adapted during ``--warmup`` transitions,
  then ``--record`` recorded transitions, every one kept; fewer where a transition is so
  slow that they would take more than ``--cell-seconds``, at least 200), timed without
  compilation (wall and CPU seconds, mass matrix and warm-up included);
  (``--kernel blocks``: the time-block kernel, ``depi.kernels.blocks``, with config.yaml's
  HMC settings and its own defaults, one sweep counted as a transition);
- the figures: seconds per transition, bulk ESS of the worst path value (arviz) per
  second, and CPU seconds per effective sample of the worst value;
- the seeding time: one annealed relaxation of the default seeding (``relax_ladder`` x
  ``relax_transitions`` tempered HMC transitions, then L-BFGS-B; a chain makes
  ``relax_starts`` = 16 of them), measured where the path has at most ``--seed-max``
  values (beyond that one relaxation takes longer than this benchmark's budget; null).

The exponents are the least-squares fit log(cost) = c + a log m + b log D over all cells
(cost: CPU seconds per effective sample of the worst value). The worst value's ESS is the
minimum over (m + 1) D estimates, so it is biased low more on larger paths; the fit
includes that, as a user would see it. The figure (``--figure``) plots cost against m
per D and against D per m on log-log axes with the fitted slopes.

    python benchmarks/bench_scaling.py [--D 20 40 100 200] [--m 80 320 1280] [--record 1000]
        [--cell-seconds 120] [--cells-from earlier.log] [--figure docs/scaling.png]

The last line of output is one JSON object: ``cost_exponent_m``, ``cost_exponent_D``,
``cells`` (one record per cell) and the settings.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from depi import config
from depi.burnin import seed_by_relaxation
from depi.ess import ess_bulk
from depi.experiment import make_problem, twin_data
from depi.kernels import banded, blocks, hmc
from depi.relax import relax
from depi.sampler import SamplerSettings, init_state, sample

ROOT = Path(__file__).resolve().parents[1]


def cell_config(D: int, m: int, leapfrog: int = 0, integrator: str | None = None, factor_drop: float | None = None):
    raw = config.load(ROOT / "config" / "config.yaml").to_dict()
    if factor_drop is not None:
        raw["sampler"]["hmc_factor_drop"] = factor_drop
    if leapfrog:
        raw["sampler"].update(hmc_leapfrog=leapfrog, hmc_trajectory=0.0, hmc_integrator="leapfrog")
    if integrator:
        raw["sampler"]["hmc_integrator"] = integrator
    raw["experiment"] = f"scaling-D{D}-m{m}"
    raw["model"]["D"] = D
    raw["twin"].update(m=m, m_pred=0, observed=[a for a in range(D) if a % 5 in (0, 3)])
    return config.from_dict(raw)


def run_cell(D: int, m: int, warmup: int, record: int, seed_max: int, budget: float, leapfrog: int = 0,
             integrator: str | None = None, factor_drop: float | None = None, kernel: str = "hmc") -> dict:
    cfg = cell_config(D, m, leapfrog, integrator, factor_drop)
    data = twin_data(cfg, m_pred=0)
    problem = make_problem(cfg, data)
    t0 = time.perf_counter()
    r = relax(problem, data.truth[: m + 1].copy(), np.asarray(data.params, dtype=float), method="lbfgs",
              gtol=float(cfg.sampler.relax_gtol))  # fmt: skip
    relax_s = time.perf_counter() - t0
    settings = SamplerSettings(**{**vars(cfg.sampler), "kernel": kernel, "burnin": "paper", "anneal_sweeps": 0,
                                  "settle_sweeps": 0, "hmc_warmup": warmup, "thin": 1, "trace_stride": 100})  # fmt: skip
    state = init_state(problem, settings, 0)
    state.path, state.params = r.path.copy(), r.params.copy()
    compile_state = state.copy()
    sample(problem, dataclasses.replace(settings, hmc_warmup=1), compile_state, 2)  # compile
    w, c = time.perf_counter(), time.process_time()
    warm = sample(problem, settings, state, warmup)
    per = (time.perf_counter() - w) / warmup
    if budget > 0:  # fewer recorded transitions where they are slow, at least 200
        record = int(min(record, max(200, budget / per)))
    trace = sample(problem, settings, state, record)
    wall, cpu = time.perf_counter() - w, time.process_time() - c
    n = trace.sample_sweep.size
    x = np.concatenate([trace.samples_path.reshape(n, -1), trace.samples_params], axis=1)[None]
    ess = ess_bulk(np.moveaxis(x, 2, 0))  # arviz's bulk ESS, all values at once (depi.ess)
    worst = float(ess[: -problem.K].min())
    seeding = None
    if (m + 1) * D <= seed_max:
        s1 = dataclasses.replace(cfg.sampler, relax_starts=1)
        t0 = time.perf_counter()
        seed_by_relaxation(problem, s1, np.random.default_rng(0))
        seeding = time.perf_counter() - t0
    rec = trace.trace_sweep >= warmup
    out = {"D": D, "m": m, "values": (m + 1) * D + problem.K, "transitions": warmup + record, "warmup": warmup,
           "recorded": record,
           "seconds": wall, "cpu_seconds": cpu, "seconds_per_transition": wall / (warmup + record),
           "ess_worst": worst, "ess_params": float(ess[-problem.K:].min()), "ess_per_s_worst": worst / wall,
           "cpu_s_per_ess_worst": cpu / worst, "kernel": kernel, "step": float(state.kernels[kernel].step[0]),
           "leapfrog_steps": hmc.leapfrog_steps(settings.hmc_leapfrog, settings.hmc_trajectory,
                                                float(state.kernels[kernel].step[0])),
           "accept": float(np.nanmean(trace.accept[rec, 0])), "warmup_accept": float(np.nanmean(warm.accept[:, 0])),
           "factor_offsets_per_row": factor_offsets(problem, settings, state.kernels[kernel]),
           "band_width": int(state.kernels[kernel].band.shape[1]), "hmc_factor_drop": float(settings.hmc_factor_drop),
           "relax_seconds": relax_s,
           "seeding_seconds_per_relaxation": seeding}  # fmt: skip
    print("cell", json.dumps(out), flush=True)
    return out


def factor_offsets(problem, settings, kstate) -> int:
    """The band offsets per row the kernel's factor keeps (of the band's w + 1)."""
    if settings.kernel == "blocks":
        fac = blocks.factors(kstate, problem.D, int(settings.blocks_rows), int(settings.blocks_offsets),
                             float(settings.hmc_factor_drop))  # fmt: skip
        return int(fac.cols.shape[2])
    return int(banded.columns(kstate.band).values.shape[1])


def fit(cells: list[dict]) -> tuple[float, float]:
    """(a, b) of log(cost) = c + a log m + b log D, least squares."""
    A = np.array([[1.0, np.log(c["m"]), np.log(c["D"])] for c in cells])
    y = np.log([c["cpu_s_per_ess_worst"] for c in cells])
    coef = np.linalg.lstsq(A, y, rcond=None)[0]
    return float(coef[1]), float(coef[2])


def figure(cells: list[dict], a: float, b: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for D in sorted({c["D"] for c in cells}):
        row = sorted((c["m"], c["cpu_s_per_ess_worst"]) for c in cells if c["D"] == D)
        ax1.loglog(*zip(*row), "o-", label=f"D = {D}")
    for m in sorted({c["m"] for c in cells}):
        row = sorted((c["D"], c["cpu_s_per_ess_worst"]) for c in cells if c["m"] == m)
        ax2.loglog(*zip(*row), "s-", label=f"m = {m}")
    ax1.set(xlabel="window length m", ylabel="CPU s per effective sample (worst value)",
            title=f"fitted exponent in m: {a:.2f}")  # fmt: skip
    ax2.set(xlabel="dimension D", title=f"fitted exponent in D: {b:.2f}")
    for ax in (ax1, ax2):
        ax.legend()
        ax.grid(True, which="both", alpha=0.3)
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--D", type=int, nargs="+", default=[20, 40, 100, 200])
    ap.add_argument("--m", type=int, nargs="+", default=[80, 320, 1280])
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--record", type=int, default=1000)
    ap.add_argument("--seed-max", type=int, default=30_000, help="seeding measured up to this many path values")
    ap.add_argument("--cell-seconds", type=float, default=120.0,
                    help="recorded transitions per cell cut to about this many seconds (at least 200; 0: no cut)")
    ap.add_argument("--figure", type=Path, default=None, help="write the log-log figure here (PNG)")
    ap.add_argument("--cells-from", type=Path, default=None,
                    help="reuse the cells of an earlier run's output (its 'cell' lines), run only the others")
    ap.add_argument("--leapfrog", type=int, default=0,
                    help="this many fixed leapfrog steps per transition instead of config.yaml's integration time")
    ap.add_argument("--integrator", choices=("leapfrog", "split"), default=None,
                    help="the HMC integrator (sampler.hmc_integrator; default: config.yaml's, split)")
    ap.add_argument("--factor-drop", type=float, default=None,
                    help="hmc_factor_drop instead of config.yaml's (0: the mass matrix's whole band)")
    ap.add_argument("--kernel", choices=("hmc", "blocks"), default="hmc",
                    help="hmc: config.yaml's kernel; blocks: HMC in time blocks (depi.kernels.blocks, its defaults)")
    ap.add_argument("--skip", nargs="*", default=[], metavar="D,m", help="cells not to run (e.g. 200,1280)")
    args = ap.parse_args(argv)
    skip = {tuple(int(v) for v in c.split(",")) for c in args.skip}
    print(f"load average at start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}", flush=True)
    done = {}
    if args.cells_from:
        for line in args.cells_from.read_text().splitlines():
            if line.startswith("cell "):
                c = json.loads(line[5:])
                done[(c["D"], c["m"])] = c
                print(line, flush=True)
    cells = [done.get((D, m)) or run_cell(D, m, args.warmup, args.record, args.seed_max, args.cell_seconds,
                                          args.leapfrog, args.integrator, args.factor_drop, args.kernel)
             for m in args.m for D in args.D if (D, m) not in skip]  # fmt: skip
    print(json.dumps({"skipped": sorted(skip)}), flush=True)
    a, b = fit(cells)
    if args.figure:
        figure(cells, a, b, args.figure)
    print(f"load average at end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}", flush=True)
    # The settings of the cells run here (each cell's own: its "warmup" and "recorded").
    print(json.dumps({"cost_exponent_m": a, "cost_exponent_D": b, "warmup": args.warmup, "record": args.record,
                      "leapfrog": args.leapfrog, "integrator": args.integrator, "factor_drop": args.factor_drop, "kernel": args.kernel, "cells_from": str(args.cells_from) if args.cells_from else None,
                      "cells": cells}))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
