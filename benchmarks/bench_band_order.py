"""What the band's component order (depi.kernels.banded.band_order) saves per leapfrog
step: HMC transitions of 8 fixed steps on the scaling benchmark's Lorenz96 cells, with the
mass matrix's band in the natural order of the components (width 2D - 1) and in the band
order (D + 8), at the twin's truth, back to back; and the time to factor it.

    python benchmarks/bench_band_order.py [--cells 20x80,20x1280,100x80,200x80,200x320]

Prints one line per cell, then one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_scaling import cell_config  # noqa: E402

from depi.experiment import make_problem, twin_data  # noqa: E402
from depi.gauss_newton import gauss_newton_factor  # noqa: E402
from depi.kernels import hmc  # noqa: E402
from depi.kernels.common import Schedule  # noqa: E402
from depi.sampler import SamplerSettings  # noqa: E402


def step_time(D: int, m: int, natural: bool) -> dict:
    cfg = cell_config(D, m)
    data = twin_data(cfg, m_pred=0)
    problem = make_problem(cfg, data)
    if natural:  # before band_order: 0 .. D-1 within a row
        problem.__dict__["band"] = (np.arange(D, dtype=np.int64), 2 * D - 1)
    path, params = data.truth[: m + 1].copy(), np.asarray(data.params, dtype=float)
    t0 = time.perf_counter()
    band, border = gauss_newton_factor(problem, path, params)
    factor_s = time.perf_counter() - t0
    # The kernel's own initial state (so that a new field cannot break this), with step 0.05 and the factor.
    state = hmc.init(problem, SamplerSettings())._replace(step=np.full(1, 0.05), band=band, border=border)
    sched = Schedule(0, 1.0, 0, False, 20, 1.0, 0.8, False)
    leap = hmc.Leapfrog(8, 0.0, 0.2)
    rng = np.random.default_rng(0)
    kernels = problem.model.kernels
    kernels.hmc_advance(path.copy(), params.copy(), state, problem.target, sched, leap, rng, 1)  # compile
    n = max(2, int(3e7 / ((m + 1) * D * D)))
    t0 = time.perf_counter()
    kernels.hmc_advance(path.copy(), params.copy(), state, problem.target, sched, leap, rng, n)
    return {"us_per_step": (time.perf_counter() - t0) / (8 * n) * 1e6, "factor_seconds": factor_s,
            "band_width": band.shape[1] - 1}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", default="20x80,20x1280,100x80,200x80,200x320", help="DxM,... (Lorenz96 D, window m)")
    args = ap.parse_args()
    out = []
    for cell in args.cells.split(","):
        D, m = map(int, cell.split("x"))
        natural, ordered = step_time(D, m, True), step_time(D, m, False)
        row = {"D": D, "m": m, "natural": natural, "band_order": ordered,
               "speedup": natural["us_per_step"] / ordered["us_per_step"]}  # fmt: skip
        print(f"D = {D}, m = {m}: {natural['us_per_step']:.0f} us per leapfrog step (w = {natural['band_width']}, "
              f"factor {natural['factor_seconds']:.2f} s) -> {ordered['us_per_step']:.0f} us (w = "
              f"{ordered['band_width']}, factor {ordered['factor_seconds']:.2f} s): {row['speedup']:.2f} x",
              flush=True)  # fmt: skip
        out.append(row)
    print(json.dumps({"cells": out}))


if __name__ == "__main__":
    main()
