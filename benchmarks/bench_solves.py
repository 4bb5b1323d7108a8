"""What the mass matrix's band factor costs per leapfrog step: in float64, in float32,
and with the gap of ``hmc_factor_drop``.

On the scaling benchmark's Lorenz96 twin at ``--D`` x ``--m`` (``bench_scaling.cell_config``),
from the minimum relaxed from the truth:

- the two triangular solves of a leapfrog step (``depi.kernels.banded``) on the
  Gauss-Newton factor there: its whole band in float64 and rounded to float32, and the
  factor with config.yaml's ``hmc_factor_drop`` (``depi.gauss_newton.factor``: the band's
  offsets kept, in the dtype the kernel keeps it in), milliseconds each (the best of
  ``--reps``), and the bytes of one layout;
- ``--transitions`` HMC transitions of config.yaml's kernel from that minimum (the start
  of its warm-up, so short steps and many of them), seconds each: the whole band in
  float64 (``depi.kernels.banded.FLOAT32_ENTRIES`` raised past it, ``hmc_factor_drop`` 0),
  the whole band as the kernel keeps it (float32 above ``FLOAT32_ENTRIES`` entries,
  ``hmc_factor_drop`` 0), and config.yaml's kernel (its ``hmc_factor_drop``), with the
  adapted step and f after them (the whole-band two agree to about 1e-8: their mass
  matrices differ by the rounding; the gapped one is another mass matrix, so its chain
  is another chain).

    python benchmarks/bench_solves.py [--D 200] [--m 320] [--transitions 30]

The last line of output is one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_scaling import cell_config  # noqa: E402

from depi import gauss_newton  # noqa: E402
from depi.experiment import make_problem, twin_data  # noqa: E402
from depi.kernels import banded  # noqa: E402
from depi.relax import relax  # noqa: E402
from depi.sampler import SamplerSettings, init_state, sample  # noqa: E402


def best_ms(solve, layout, border, v, reps: int) -> float:
    best = np.inf
    for _ in range(reps + 1):  # the first call compiles this dtype's variant
        x = v.copy()
        t = time.perf_counter()
        solve(layout, border, x)
        best = min(best, time.perf_counter() - t)
    return 1e3 * best


def transitions(problem, settings, path, params, n: int, float32_entries: int) -> dict:
    saved = banded.FLOAT32_ENTRIES
    banded.FLOAT32_ENTRIES = float32_entries
    try:
        state = init_state(problem, settings, 0)
        state.path, state.params = path.copy(), params.copy()
        sample(problem, dataclasses.replace(settings, hmc_warmup=1), state.copy(), 2)  # compile
        wall, cpu = time.perf_counter(), time.process_time()
        sample(problem, settings, state, n)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    finally:
        banded.FLOAT32_ENTRIES = saved
    hmc = state.kernels["hmc"]
    return {"band_dtype": str(hmc.band.dtype), "seconds_per_transition": wall / n, "cpu_per_transition": cpu / n,
            "step": float(hmc.step[0]), "f": float(state.params[0])}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--D", type=int, default=200)
    ap.add_argument("--m", type=int, default=320)
    ap.add_argument("--transitions", type=int, default=30)
    ap.add_argument("--reps", type=int, default=10)
    args = ap.parse_args(argv)
    cfg = cell_config(args.D, args.m)
    data = twin_data(cfg, m_pred=0)
    problem = make_problem(cfg, data)
    r = relax(problem, data.truth[: args.m + 1].copy(), np.asarray(data.params, dtype=float), method="lbfgs",
              gtol=float(cfg.sampler.relax_gtol))  # fmt: skip
    band, border = gauss_newton.gauss_newton_factor(problem, r.path, r.params)
    drop = float(cfg.sampler.hmc_factor_drop)
    gapped = gauss_newton.mass_matrix(*gauss_newton.gauss_newton_factor(problem, r.path, r.params, drop=drop))
    v = np.random.default_rng(0).standard_normal(border.shape[0])
    out = {"D": args.D, "m": args.m, "values": border.shape[0], "band_entries": band.size,
           "float32_entries": banded.FLOAT32_ENTRIES, "hmc_factor_drop": drop}  # fmt: skip
    for name, b, bo in (("float64", band, border), ("float32", band.astype(np.float32), border), ("gapped", *gapped)):
        cols, rowb = banded.columns(b), banded.rows_backward(b)
        out[f"kept_offsets_{name}"] = [[0, cols.near], [cols.far, b.shape[1] - 1]]
        out[f"solve_lower_ms_{name}"] = best_ms(banded.solve_lower, cols, bo, v, args.reps)
        out[f"solve_upper_ms_{name}"] = best_ms(banded.solve_upper, rowb, bo, v, args.reps)
        out[f"layout_mb_{name}"] = cols.values.nbytes / 1e6
        w = b.shape[1] - 1
        kept = f"offsets 0..{cols.near} and {cols.far}..{w}" if cols.far <= w else f"offsets 0..{w}"
        print(f"{name} ({cols.values.dtype}, {kept}): solve_lower "
              f"{out[f'solve_lower_ms_{name}']:.2f} ms, solve_upper {out[f'solve_upper_ms_{name}']:.2f} ms, one layout "
              f"{out[f'layout_mb_{name}']:.1f} MB", flush=True)  # fmt: skip
    settings = SamplerSettings(**{**vars(cfg.sampler), "kernel": "hmc", "burnin": "paper", "anneal_sweeps": 0,
                                  "settle_sweeps": 0, "hmc_warmup": 10, "thin": 1, "trace_stride": 100})  # fmt: skip
    whole = dataclasses.replace(settings, hmc_factor_drop=0.0)
    for label, entries, s in (("float64", band.size, whole), ("float32", banded.FLOAT32_ENTRIES, whole),
                              ("default", banded.FLOAT32_ENTRIES, settings)):  # fmt: skip
        out[f"transitions_{label}"] = t = transitions(problem, s, r.path, r.params, args.transitions, entries)
        print(f"{label} ({t['band_dtype']} band): {t['seconds_per_transition']:.3f} s per transition "
              f"(CPU {t['cpu_per_transition']:.3f}), step {t['step']:.6g}, f {t['f']:.10f}", flush=True)  # fmt: skip
    per = {k: out[f"transitions_{k}"]["seconds_per_transition"] for k in ("float64", "float32", "default")}
    out["speedup"] = per["float64"] / per["default"]
    out["speedup_over_whole_band"] = per["float32"] / per["default"]
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
