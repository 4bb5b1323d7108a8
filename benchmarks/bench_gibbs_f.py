"""What a sampler moving the window in time blocks would meet, on the scaling benchmark's
Lorenz96 cells: how fast f would mix if it were drawn given the path (a Gibbs split of f
from the path), and how far in time the path's values are correlated given f (how long
the blocks and their overlaps must be).

Lorenz96's F is affine in f (dF_a/df = 1), so g is affine in f (dg/df = -dt) and f given
the path is exactly Gaussian with sd 1 / sqrt(Rf m D dt^2) (equal weights). The marginal
sd is the Laplace one: the f-f entry of the inverse Gauss-Newton Hessian at the minimum
relaxed from the truth (one band solve). For a Gaussian posterior, alternating exact draws
of f given the path and of the path given f make f an AR(1) chain with lag-1
autocorrelation rho = 1 - (sd given the path / marginal sd)^2, so (1 - rho) / (1 + rho)
effective draws per sweep.

The path's correlation in time given f is the Laplace one too: H_XX^-1 (the path block of
the same factor, f fixed) applied to the unit vector of x_a(n0) at the window's middle n0,
for a = 0 (observed) and 1 (unobserved); ``corr_envelope`` is, for each lag k, the largest
|correlation| of x_a(n0) with any x_b(n0 + k).

Prints a line per cell, then one JSON line ``{"cells": [...]}``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_scaling import cell_config  # noqa: E402

from depi.experiment import make_problem, twin_data  # noqa: E402
from depi.gauss_newton import gauss_newton_factor, solve, to_band  # noqa: E402
from depi.kernels.banded import columns, rows_backward, solve_lower, solve_upper  # noqa: E402
from depi.relax import relax  # noqa: E402

LAGS = (0, 2, 5, 10, 20, 40, 80)


def correlation_envelope(problem, band, n0: int, a: int) -> dict:
    """{lag k: max over b of |corr(x_a(n0), x_b(n0 + k))|} under H_XX^-1 (f fixed)."""
    m1, D = problem.m + 1, problem.D
    N = m1 * D
    idx = to_band(problem)[:N]
    cols, rowb, no_border = columns(band), rows_backward(band), np.zeros((N, 0))

    def column(i):  # H_XX^-1 e_i in the natural order
        v = np.zeros(N)
        v[idx[i]] = 1.0
        solve_lower(cols, no_border, v)
        solve_upper(rowb, no_border, v)
        return v[idx]

    c = column(n0 * D + a)
    out = {}
    for k in LAGS:
        if n0 + k < m1:
            var = np.array([column((n0 + k) * D + b)[(n0 + k) * D + b] for b in range(D)])
            out[k] = float(np.max(np.abs(c[(n0 + k) * D : (n0 + k + 1) * D]) / np.sqrt(c[n0 * D + a] * var)))
    return out


def minimum_from_truth(D: int, m: int):
    """(cfg, problem, relaxation) of a scaling cell: the minimum relaxed (damped Gauss-Newton) from the truth."""
    cfg = cell_config(D, m)
    data = twin_data(cfg, m_pred=0)
    problem = make_problem(cfg, data)
    r = relax(problem, data.truth[: m + 1].copy(), np.asarray(data.params, dtype=float), method="gn", gtol=1e-6)  # fmt: skip
    return cfg, problem, r


def f_precision_given_path(problem) -> float:
    """d^2 A0 / df^2 = Rf m (sum of the weights) dt^2: f's precision given the path (g affine in f, dg/df = -dt)."""
    t = problem.target
    dt = 2.0 * t.hdt
    return float(t.Rf * np.sum(t.wf) * problem.m * dt * dt)


def cell(D: int, m: int) -> dict:
    _, problem, r = minimum_from_truth(D, m)
    band, border = gauss_newton_factor(problem, r.path, r.params)
    N = (m + 1) * D
    e = np.zeros(N + 1)
    e[N] = 1.0
    marginal = float(np.sqrt(solve(band, border, e, to_band(problem))[N]))
    given_path = float(1.0 / np.sqrt(f_precision_given_path(problem)))
    rho = 1.0 - (given_path / marginal) ** 2
    observed = problem.obs.mask.any(axis=0)
    envelope = {f"x{a}({'observed' if observed[a] else 'unobserved'})": correlation_envelope(problem, band, m // 2, a)
                for a in (0, 1)}  # fmt: skip
    return {"D": D, "m": m, "sd_marginal": marginal, "sd_given_path": given_path, "ratio": given_path / marginal,
            "rho": rho, "ess_per_sweep": (1.0 - rho) / (1.0 + rho), "corr_envelope": envelope}  # fmt: skip


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cells", default="20x80,20x320,20x1280,100x80,100x320", help="DxM,... (Lorenz96 D, window m)")  # fmt: skip
    args = ap.parse_args(argv)
    out = []
    for c in args.cells.split(","):
        row = cell(*map(int, c.split("x")))
        print(f"D = {row['D']}, m = {row['m']}: sd of f {row['sd_marginal']:.4f} marginal, {row['sd_given_path']:.4f} "
              f"given the path (ratio {row['ratio']:.3f}): lag-1 autocorrelation {row['rho']:.3f}, "
              f"{row['ess_per_sweep']:.3f} effective draws per sweep", flush=True)  # fmt: skip
        for name, env in row["corr_envelope"].items():
            print(f"    {name} at n = {row['m'] // 2}, largest |correlation| at lag k given f: "
                  + ", ".join(f"{k}: {v:.3f}" for k, v in env.items()), flush=True)  # fmt: skip
        out.append(row)
    print(json.dumps({"cells": out}))


if __name__ == "__main__":
    main()
