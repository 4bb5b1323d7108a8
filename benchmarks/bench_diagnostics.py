"""The summary's convergence diagnostics, arviz against depi.ess: bulk ESS, tail ESS and
rank-normalised R-hat of every value, on draws of the main job's shape (4 chains x 2,000
thinned draws of its 1,621 path values and f; AR(1) chains of autocorrelation --phi, seeded),
back to back in one process; checks that the numbers are equal bit for bit.

    python benchmarks/bench_diagnostics.py [--values 1621] [--chains 4] [--draws 2000] [--phi 0.5]
        [--arviz-values N]   # arviz on the first N values only (default: all)

Prints seconds per call and per value for each, then one JSON object.
"""

from __future__ import annotations

import argparse
import json
import time

import arviz as az
import numpy as np

from depi import ess


def draws(values: int, chains: int, n: int, phi: float = 0.5, seed: int = 0) -> np.ndarray:
    """(chain, draw, value): AR(1) chains of unit innovations."""
    rng = np.random.default_rng(seed)
    e = rng.normal(size=(chains, n, values))
    x = np.empty_like(e)
    x[:, 0] = e[:, 0]
    for t in range(1, n):
        x[:, t] = phi * x[:, t - 1] + e[:, t]
    return x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--values", type=int, default=1621)
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--draws", type=int, default=2000)
    ap.add_argument("--phi", type=float, default=0.5, help="autocorrelation (arviz's loop runs longer near 1)")
    ap.add_argument("--arviz-values", type=int, default=None)
    a = ap.parse_args()
    d = draws(a.values, a.chains, a.draws, a.phi)
    x = np.moveaxis(d, 2, 0)
    ess.rhat(x[:2])  # load the jitted loops from Numba's cache (or compile them) first
    ess.ess_bulk(x[:2])
    t0 = time.perf_counter()
    ours = [ess.ess_bulk(x), ess.ess_tail(x), ess.rhat(x)]
    t_ours = time.perf_counter() - t0
    k = a.values if a.arviz_values is None else min(a.arviz_values, a.values)
    ds = az.convert_to_dataset(d[:, :, :k])
    t0 = time.perf_counter()
    theirs = [az.ess(ds, method="bulk")["x"].values, az.ess(ds, method="tail")["x"].values, az.rhat(ds)["x"].values]
    t_arviz = time.perf_counter() - t0
    equal = all(np.array_equal(o[:k], t, equal_nan=True) for o, t in zip(ours, theirs))
    out = {
        "values": a.values, "chains": a.chains, "draws": a.draws, "phi": a.phi,
        "depi_seconds": t_ours, "depi_ms_per_value": 1e3 * t_ours / a.values,
        "arviz_values": k, "arviz_seconds": t_arviz, "arviz_ms_per_value": 1e3 * t_arviz / k,
        "speedup": (t_arviz / k) / (t_ours / a.values), "bit_identical": equal,
    }  # fmt: skip
    print(f"depi.ess: {t_ours:.2f} s for {a.values} values ({out['depi_ms_per_value']:.3f} ms a value)")
    print(f"arviz:    {t_arviz:.2f} s for {k} values ({out['arviz_ms_per_value']:.3f} ms a value)")
    print(f"{out['speedup']:.0f} x faster per value; bit for bit equal: {equal}")
    print(json.dumps(out))
    if not equal:
        raise SystemExit("depi.ess and arviz differ")


if __name__ == "__main__":
    main()
