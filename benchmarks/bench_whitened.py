"""Where a chain's slow directions are, in the mass matrix's whitened coordinates.

One chain of the config's kernel (``--warmup`` + ``--record`` transitions, every one
kept) from the minimum nearest the twin's truth (damped Gauss-Newton from it), as
``bench_nakl.py`` starts its chains. Its draws are mapped to w = L^T z (L the final mass
matrix's factor, z the flat point), where the mass matrix's Gaussian would make every
coordinate standard normal, and reported:

- bulk ESS of the path values (min, 1 %, 10 %, median) and of the parameters;
- the whitened draws' sample covariance: its largest eigenvalues beside the noise edge
  (1 + sqrt(S / n))^2 that n independent standard normal draws in S coordinates would
  reach, the bulk ESS of the leading principal components, and the rows holding half of
  each one's weight;
- the whitened coordinates' bulk ESS once the leading r components are taken out of the
  draws (``--ranks``): where it rises far above the whole draws', the chain is slow in a
  few directions, and where it does not, everywhere.

    python benchmarks/bench_whitened.py [--config config/nakl.yaml] [--m 5000]
        [--warmup 300] [--record 700] [--ranks 1 3 5 10 20] [--seed 2]

The last line is one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from depi.burnin import flat
from depi.config import from_dict
from depi.ess import ess_bulk
from depi.experiment import make_problem, twin_data
from depi.guard import overlaid
from depi.kernels.banded import columns, times_upper
from depi.relax import relax
from depi.sampler import init_state, sample


def quantiles(x) -> list[float]:
    return np.round(np.nanpercentile(x, [0, 1, 10, 50]), 1).tolist()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="config/nakl.yaml")
    ap.add_argument("--m", type=int, default=None, help="window length (default: the config's)")
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--record", type=int, default=700)
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 3, 5, 10, 20])
    ap.add_argument("--seed", type=int, default=2, help="the chain's generator seed")
    args = ap.parse_args()
    if args.record < 4:
        ap.error(f"--record: at least 4 draws for an ESS, got {args.record}")
    root = Path(__file__).resolve().parents[1]
    raw = overlaid(root / "config/config.yaml", [args.config])  # what snakemake --configfile runs
    if args.m is not None:
        raw["twin"]["m"] = args.m
    cfg = from_dict(raw)
    if cfg.sampler.kernel not in ("hmc", "mala"):
        ap.error(f"--config: the whitened coordinates are a gradient kernel's (hmc, mala), not "
                 f"{cfg.sampler.kernel}'s")  # fmt: skip
    data = twin_data(cfg)
    problem = make_problem(cfg, data)
    m, D, K = problem.m, problem.D, problem.K
    near = relax(problem, data.truth[: m + 1], data.params, method="gn", gtol=0.1)
    print(f"minimum nearest the truth: A0 = {near.action:.1f}", flush=True)
    settings = dataclasses.replace(cfg.sampler, hmc_warmup=args.warmup, thin=1, end_stride=10, trace_stride=1)
    chain = init_state(problem, settings, args.seed, start=(near.path, near.params))
    t0 = time.perf_counter()
    trace = sample(problem, settings, chain, settings.burnin_sweeps + args.record)
    out = {"m": m, "D": D, "K": K, "seconds": time.perf_counter() - t0, "kernel": settings.kernel}
    kept = trace.sample_sweep >= settings.burnin_sweeps
    paths, params = trace.samples_path[kept], trace.samples_params[kept]
    n = int(kept.sum())
    state = chain.kernels[settings.kernel]
    out["step"] = float(state.step[0])
    out["acceptance"] = float(np.nanmean(trace.accept[trace.trace_sweep >= settings.burnin_sweeps, 0]))
    out["path_ess_min_1_10_50"] = quantiles(ess_bulk(paths.reshape(n, -1).T[:, None, :]))
    ess_params = ess_bulk(params.T[:, None, :])
    out["params_ess"] = dict(zip(problem.model.param_names, np.round(ess_params, 1).tolist()))
    out["params_ess_min"] = float(np.nanmin(ess_params))

    layout = columns(np.ascontiguousarray(state.band, dtype=float))
    W = np.empty((n, (m + 1) * D + K))
    for i in range(n):
        times_upper(layout, state.border, flat(problem, paths[i], params[i]), W[i])
    S = W.shape[1]
    centred = W - W.mean(axis=0)
    u, sv, vt = np.linalg.svd(centred, full_matrices=False)
    lam = sv * sv / (n - 1)
    spread = np.percentile(centred.var(axis=0), [50, 90, 99])
    out["whitened_variance_median_90_99"] = np.round(spread, 2).tolist()
    out["eigenvalues"] = np.round(lam[:12], 1).tolist()
    out["noise_edge"] = float((1.0 + np.sqrt(S / (n - 1))) ** 2)
    scores = u * sv
    out["pc_ess"] = np.round(ess_bulk(scores[:, :12].T[:, None, :]), 1).tolist()
    rows = []
    for j in range(min(4, vt.shape[0])):
        weight = (vt[j, : (m + 1) * D] ** 2).reshape(m + 1, D).sum(axis=1)  # per row, in the band's order
        order = np.argsort(-weight)
        half = int(np.searchsorted(np.cumsum(weight[order]), 0.5 * weight.sum())) + 1
        rows.append({"parameters_share": round(float(np.sum(vt[j, (m + 1) * D :] ** 2)), 3),
                     "rows_holding_half": [int(order[:half].min()), int(order[:half].max()), half]})  # fmt: skip
    out["pc_rows"] = rows
    out["whitened_ess_min_1_10_50"] = quantiles(ess_bulk(W.T[:, None, :]))
    out["residual_ess_min_1_10_50"] = {}
    for r in args.ranks:
        r = min(r, vt.shape[0])
        residual = centred - scores[:, :r] @ vt[:r]
        out["residual_ess_min_1_10_50"][str(r)] = quantiles(ess_bulk(residual.T[:, None, :]))
    for key in ("step", "acceptance", "path_ess_min_1_10_50", "params_ess_min", "eigenvalues", "noise_edge",
                "pc_ess", "pc_rows", "whitened_ess_min_1_10_50", "residual_ess_min_1_10_50"):  # fmt: skip
        print(f"{key}: {out[key]}", flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
