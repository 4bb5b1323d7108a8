"""A prototype of the sampler the scaling argument asks for (README: Scaling), to measure
whether its effective draws per sweep hold as the window grows: the path moved in time
blocks given their neighbours and f, and f drawn exactly given the path.

On the scaling benchmark's Lorenz96 cells (``bench_scaling.cell_config``), from the
minimum relaxed from the truth. One sweep is:

- f drawn from its exact conditional given the path (g is affine in f for Lorenz96, so f
  given the path is Gaussian: mean f - (dA0/df) / H_ff, variance 1 / H_ff with
  H_ff = Rf m D dt^2; it stays far inside its bounds here);
- one HMC transition of every block of rows [a, b) given rows a - 1 and b and f, the
  blocks ``--block`` rows long, their boundaries shifted so that no boundary stays put:
  ``--partitions`` k offsets j L / k, one drawn at random each sweep (k = 2: the two
  partitions alternate instead, the boundaries shifted by half a block every other sweep;
  with that, values by the second partition's boundary came out narrower, README). Each
  block's mass matrix is the principal submatrix of the Gauss-Newton Hessian at the start (the Hessian of the
  block's conditional there), band-Cholesky-factored once; the integration time is
  2.4 (config.yaml's ``hmc_trajectory``), ceil(2.4 / eps) leapfrog steps, with one step
  eps for all blocks adapted to acceptance 0.8 (Robbins-Monro on log eps) during
  ``--warmup`` sweeps and then fixed, so the recorded chain is an exact MCMC method.

Each block's potential and gradient are the whole window's A0 and its gradient (the other
rows' terms are constants): simple, but it makes a sweep cost O(m^2) here, so this measures
effective draws per sweep, not seconds; a real kernel would evaluate the block's own terms
(O(block) each) and its band factor. Prints the cell's bulk ESS per recorded sweep of f
and of the worst path value (depi.ess), the acceptance and the adapted step, then one JSON
line ``{"cells": [...]}``.

``--engine``: depi's own kernel (``kernel: blocks``, ``depi/kernels/blocks.py``, which
grew from this prototype: each block's own terms and factor, the parameters by HMC given
the path) instead of the prototype, through ``bench_ess.run_depi`` from the same start;
its seconds are real.

``--check N``: on each cell, also N recorded transitions of depi's default kernel (the
whole window, config.yaml's HMC, ``bench_ess.run_depi``) from the same start, and every
value's mean and RMS of the two compared in Monte Carlo standard errors
(``bench_ess.ess_and_mcse``; limit ``--z`` 4.5, with the power check that a 5 % wider
spread of the block sampler would show); the exit status is 1 if they disagree.

    python benchmarks/bench_blocks.py [--cells 20x80,20x320,20x1280] [--block 80]
        [--partitions 4] [--warmup 300] [--record 1000] [--check 20000] [--engine] [--seed 0]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.linalg import cho_solve_banded, cholesky_banded

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_gibbs_f import f_precision_given_path, minimum_from_truth  # noqa: E402

from depi.ess import ess_bulk  # noqa: E402
from depi.gauss_newton import gauss_newton_matrix  # noqa: E402

TRAJECTORY = 2.4


def block_metric(band: np.ndarray, order: np.ndarray, a: int, b: int, D: int) -> np.ndarray:
    """The lower Cholesky factor of the Gauss-Newton Hessian's principal submatrix over
    rows [a, b), in the natural order (row by row, components 0..D-1), in scipy's lower
    banded form (``Lb[k, i] = L[i + k, i]``, 2D - 1 subdiagonals). ``band`` is the
    Hessian's lower band in the band order (band[i, j] = H[i, i - j]; row n's values at
    n D + order[c])."""
    lo, n = a * D, (b - a) * D
    H = np.zeros((n, n))
    for i in range(lo, lo + n):
        for j in range(min(band.shape[1], i - lo + 1)):
            H[i - lo, i - j - lo] = H[i - j - lo, i - lo] = band[i, j]
    perm = (np.arange(b - a)[:, None] * D + order[None, :]).ravel()
    H = H[np.ix_(perm, perm)]
    w = min(2 * D - 1, n - 1)
    ab = np.zeros((w + 1, n))
    for k in range(w + 1):
        ab[k, : n - k] = np.diagonal(H, -k)
    assert np.all(np.tril(H, -(w + 1)) == 0.0)  # the natural order's band holds the whole block
    return cholesky_banded(ab, lower=True)


def lower_times(Lb: np.ndarray, z: np.ndarray) -> np.ndarray:
    """L z for L in lower banded form."""
    out = np.zeros_like(z)
    n = z.size
    for k in range(Lb.shape[0]):
        out[k:] += Lb[k, : n - k] * z[: n - k]
    return out


def partitions(m1: int, L: int, k: int = 2) -> list[list[tuple[int, int]]]:
    """``k`` partitions of rows 0..m1-1 into blocks of at most L rows, the j-th shifted by
    j L / k (k = 2: the second shifted by L/2)."""
    out = []
    for j in range(k):
        h = (j * L) // k
        part = ([(0, min(h, m1))] if h else []) + [(a, min(a + L, m1)) for a in range(h, m1, L)]
        out.append([blk for blk in part if blk[0] < blk[1]])
    return out


def run_cell(D: int, m: int, L: int, warmup: int, record: int, seed: int = 0, k: int = 4) -> dict:
    """One cell; with ``k`` = 2 the partitions alternate, with more each sweep's is drawn at random."""
    cfg, problem, r = minimum_from_truth(D, m)
    X, f = r.path.copy(), r.params.copy()
    t = problem.target
    H_ff = f_precision_given_path(problem)
    band, _ = gauss_newton_matrix(problem, X, f)
    parts = partitions(m + 1, L, k)
    factors = [{blk: block_metric(band, t.order, *blk, D) for blk in part} for part in parts]
    rng = np.random.default_rng(seed)
    log_eps, target, acc_sum, n_acc = math.log(0.2), 0.8, 0.0, 0
    start = (X.copy(), f.copy())
    draws_x, draws_f = [], []
    t0 = time.perf_counter()
    for sweep in range(warmup + record):
        # f given the path: exact (A0 is quadratic in f).
        _, _, gf = problem.gradient(X, f)
        f = f - gf / H_ff + rng.standard_normal(f.shape) / math.sqrt(H_ff)
        U0, gX, _ = problem.gradient(X, f)  # at the new f; kept through the blocks (the proposal's if accepted)
        eps = math.exp(log_eps) * (1.0 + 0.1 * (2.0 * rng.random() - 1.0))
        steps = math.ceil(TRAJECTORY / math.exp(log_eps))
        part = sweep % 2 if k == 2 else int(rng.integers(k))
        for (a, b), Lc in factors[part].items():
            n_block = (b - a) * D
            p = lower_times(Lc, rng.standard_normal(n_block))
            H0 = U0 + 0.5 * float(p @ cho_solve_banded((Lc, True), p))
            Y = X.copy()
            g = gX[a:b].ravel()
            for _ in range(steps):
                p = p - 0.5 * eps * g
                Y[a:b] += eps * cho_solve_banded((Lc, True), p).reshape(b - a, D)
                U1, gY, _ = problem.gradient(Y, f)
                g = gY[a:b].ravel()
                p = p - 0.5 * eps * g
            H1 = U1 + 0.5 * float(p @ cho_solve_banded((Lc, True), p))
            alpha = math.exp(min(0.0, H0 - H1)) if np.isfinite(H1) else 0.0
            if rng.random() < alpha:
                X, U0, gX = Y, U1, gY
            if sweep < warmup:
                log_eps += (alpha - target) / math.sqrt(sweep + 1.0) * 0.5
            else:
                acc_sum, n_acc = acc_sum + alpha, n_acc + 1
        if sweep >= warmup:
            draws_x.append(X.ravel().copy())
            draws_f.append(float(f[0]))
        if (sweep + 1) % 100 == 0:
            print(f"  D = {D}, m = {m}: sweep {sweep + 1} of {warmup + record}, eps {math.exp(log_eps):.4f}, "
                  f"{time.perf_counter() - t0:.0f} s", flush=True)  # fmt: skip
    ess_x = ess_bulk(np.asarray(draws_x).T[:, None, :])
    ess_f = float(ess_bulk(np.asarray(draws_f)[None, None, :])[0])
    return {"D": D, "m": m, "block": L, "partitions": k, "blocks": [len(p) for p in parts], "warmup": warmup, "record": record,
            "eps": math.exp(log_eps), "leapfrog": math.ceil(TRAJECTORY / math.exp(log_eps)),
            "acceptance": acc_sum / max(n_acc, 1), "ess_f": ess_f, "ess_worst": float(np.min(ess_x)),
            "ess_median": float(np.median(ess_x)), "ess_per_sweep_f": ess_f / record,
            "ess_per_sweep_worst": float(np.min(ess_x)) / record, "f_mean": float(np.mean(draws_f)),
            "f_sd": float(np.std(draws_f)), "seconds": time.perf_counter() - t0,
            "draws": (np.asarray(draws_x).reshape(record, m + 1, D), np.asarray(draws_f)[:, None]),
            "problem": problem, "cfg": cfg, "start": start}  # fmt: skip


def engine_cell(D: int, m: int, warmup: int, record: int, seed: int = 0) -> dict:
    """One cell of depi's own block kernel (``kernel: blocks``, depi/kernels/blocks.py: its
    default blocks of 80 rows at 4 offsets, config.yaml's HMC settings) from the same
    start as :func:`run_cell`, through ``bench_ess.run_depi``."""
    import bench_ess

    cfg, problem, r = minimum_from_truth(D, m)
    start = (r.path.copy(), r.params.copy())
    settings = dataclasses.replace(bench_ess.default_kernel(cfg), kernel="blocks", hmc_warmup=warmup)
    stats, seconds, cpu, accept, state = bench_ess.run_depi(problem, settings, start, record, seed=seed)
    k = state.kernels["blocks"]
    return {"D": D, "m": m, "block": settings.blocks_rows, "partitions": settings.blocks_offsets, "engine": True,
            "warmup": warmup, "record": record, "eps": float(k.step[0]),
            "leapfrog": math.ceil(TRAJECTORY / float(k.step[0])), "acceptance": accept,
            "ess_f": float(stats["ess"][-1]), "ess_worst": float(np.min(stats["ess"][:-1])),
            "ess_median": float(np.median(stats["ess"][:-1])), "ess_per_sweep_f": float(stats["ess"][-1]) / record,
            "ess_per_sweep_worst": float(np.min(stats["ess"][:-1])) / record, "f_mean": float(stats["mean"][-1]),
            "f_sd": float(stats["rms"][-1]), "seconds": seconds, "cpu_seconds": cpu, "stats": stats,
            "problem": problem, "cfg": cfg, "start": start}  # fmt: skip


def check(row: dict, transitions: int, z: float) -> dict:
    """Means and RMS of every value against depi's default kernel from the same start."""
    import bench_ess

    ref, *_ = bench_ess.run_depi(row["problem"], bench_ess.default_kernel(row["cfg"]), row["start"], transitions)
    blk = row["stats"] if "stats" in row else bench_ess.ess_and_mcse(*row["draws"])
    z_mean = (blk["mean"] - ref["mean"]) / np.hypot(blk["mcse_mean"], ref["mcse_mean"])
    z_rms = (blk["rms"] - ref["rms"]) / np.hypot(blk["mcse_sd"], ref["mcse_sd"])
    z_wide = (1.05 * blk["rms"] - ref["rms"]) / np.hypot(blk["mcse_sd"], ref["mcse_sd"])
    return {"max_abs_z_mean": float(np.abs(z_mean).max()), "max_abs_z_rms": float(np.abs(z_rms).max()),
            "max_abs_z_rms_if_5pct_wider": float(np.abs(z_wide).max()), "z_limit": z,
            "agree": bool(np.abs(z_mean).max() < z and np.abs(z_rms).max() < z), "reference_transitions": transitions,
            "f_reference": [float(ref["mean"][-1]), float(ref["rms"][-1])]}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cells", default="20x80,20x320,20x1280", help="DxM,... (Lorenz96 D, window m)")
    ap.add_argument("--block", type=int, default=80, help="rows per block")
    ap.add_argument("--partitions", type=int, default=4,
                    help="2: two partitions alternating; more: that many offsets, one drawn at random each sweep")
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--record", type=int, default=1000)
    ap.add_argument("--check", type=int, default=0, help="this many transitions of depi's default kernel to compare with")
    ap.add_argument("--z", type=float, default=4.5)
    ap.add_argument("--engine", action="store_true",
                    help="depi's own kernel blocks (depi/kernels/blocks.py, its defaults) instead of the prototype")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.block < 2 or args.record < 4 or not 2 <= args.partitions <= args.block:
        ap.error(f"need --block >= 2, --record >= 4 and 2 <= --partitions <= --block, got --block {args.block} "
                 f"--record {args.record} --partitions {args.partitions}")  # fmt: skip
    out, status = [], 0
    for c in args.cells.split(","):
        if args.engine:
            row = engine_cell(*map(int, c.split("x")), args.warmup, args.record, args.seed)
            row["blocks"] = "depi"
        else:
            row = run_cell(*map(int, c.split("x")), args.block, args.warmup, args.record, seed=args.seed,
                           k=args.partitions)  # fmt: skip
        print(f"D = {row['D']}, m = {row['m']}: {row['blocks']} blocks of {row['block']} rows, eps {row['eps']:.4f} "
              f"({row['leapfrog']} leapfrog steps), acceptance {row['acceptance']:.2f}; ESS per recorded sweep: "
              f"f {row['ess_per_sweep_f']:.3f}, worst value {row['ess_per_sweep_worst']:.3f} (median "
              f"{row['ess_median'] / row['record']:.3f}); f = {row['f_mean']:.3f} +- {row['f_sd']:.3f}",
              flush=True)  # fmt: skip
        if args.check:
            row["check"] = check(row, args.check, args.z)
            print(f"  against depi's default kernel: {json.dumps(row['check'])}", flush=True)
            status = status or int(not row["check"]["agree"])
        out.append({k: v for k, v in row.items() if k not in ("draws", "problem", "cfg", "start", "stats")})
    print(json.dumps({"cells": out}))
    return status


if __name__ == "__main__":
    sys.exit(main())
