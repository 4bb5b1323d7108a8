"""How depi's HMC fares on the prediction posterior (``config/prediction.yaml``: the window
runs 2 time units past the data), with the variants tried for it. Since the kernel samples
the unobserved tail in model-error coordinates (``depi/kernels/tail.py``) the default
variant converges; the README keeps the state-coordinate figures measured before
(commit f1fa6ca) beside it. The independent check against NumPyro is
``bench_prediction.py``.

Every chain starts at the minimum of A0 relaxed by L-BFGS-B from the truth (A0 = 122.85:
the same minimum as the main experiment's, the unobserved future following the model
exactly) and runs config.yaml's HMC settings with ``--leapfrog`` steps per transition
(initial step 1.6 / leapfrog, so the trajectory starts 1.6 whitened units long), warm-up
``--warmup`` transitions, then ``--record`` recorded ones, every one kept. ``--refresh``
rebuilds the Gauss-Newton mass matrix at the chain's current state at the end of warm-up
windows of 100, 200, 400, 800 transitions (instead of keeping the one at the minimum).

Per chain: wall seconds, the adapted step, recorded acceptance, action level (mean, sd)
and E-BFMI (:func:`depi.diagnostics.ebfmi`); over the chains: worst bulk ESS and R-hat
(arviz, :func:`depi.diagnostics.convergence`), and the kernel checks' warnings. The last
line is one JSON object with all of it.

    python benchmarks/bench_prediction_hmc.py [--leapfrog 8] [--chains 2] [--refresh]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from depi import config
from depi.diagnostics import convergence, ebfmi, kernel_warnings
from depi.experiment import make_problem, twin_data
from depi.gauss_newton import gauss_newton_factor
from depi.kernels import hmc
from depi.reduce import recorded_acceptance
from depi.relax import relax
from depi.sampler import init_state, sample

ROOT = Path(__file__).resolve().parents[1]
WINDOWS = (100, 200, 400, 800)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--leapfrog", type=int, default=8)
    ap.add_argument("--warmup", type=int, default=2000)
    ap.add_argument("--record", type=int, default=2000)
    ap.add_argument("--chains", type=int, default=2, help="at least 2 (R-hat)")
    ap.add_argument("--refresh", action="store_true")
    args = ap.parse_args(argv)
    if args.chains < 2 or args.record < 4:
        ap.error(f"R-hat needs --chains >= 2 and --record >= 4, got --chains {args.chains} --record {args.record}")
    cfg = config.load(ROOT / "config" / "prediction.yaml")
    data = twin_data(cfg, m_pred=0)
    problem = make_problem(cfg, data)
    m = problem.m
    r = relax(problem, data.truth[: m + 1].copy(), np.asarray(data.params, dtype=float), method="lbfgs", gtol=0.1)
    print(f"start: A0 = {r.action:.2f}", flush=True)
    base = config.load(ROOT / "config" / "config.yaml").sampler
    s = dataclasses.replace(base, kernel="hmc", burnin="paper", anneal_sweeps=0, settle_sweeps=0,
                            hmc_warmup=args.warmup, hmc_leapfrog=args.leapfrog, hmc_step=1.6 / args.leapfrog,
                            thin=1, trace_stride=10, end_stride=10)  # fmt: skip
    if args.refresh and sum(WINDOWS) >= args.warmup:
        raise SystemExit(f"--warmup must exceed the refresh windows' {sum(WINDOWS)} transitions")
    draws, chains, tunings, accepts = [], [], [], []
    for c in range(args.chains):
        st = init_state(problem, s, c + 1)
        st.path, st.params = r.path.copy(), r.params.copy()
        t0 = time.perf_counter()
        done = 0
        for w in WINDOWS if args.refresh else ():
            sample(problem, s, st, w)
            done += w
            rows = hmc.preconditioned_rows(problem.target)
            band, border = gauss_newton_factor(problem.head(rows), st.path[:rows], st.params)
            st.kernels["hmc"] = st.kernels["hmc"]._replace(band=band, border=border)
        tr = sample(problem, s, st, args.warmup + args.record - done)
        k = st.kernels["hmc"]
        rec = tr.trace_sweep >= args.warmup
        tunings.append(k)
        accepts.append(recorded_acceptance([tr], args.warmup, s.hmc_target_accept))
        chains.append({"seconds": time.perf_counter() - t0, "step": float(k.step[0]), "accept": accepts[-1],
                       "action_mean": float(tr.action[rec].mean()), "action_sd": float(tr.action[rec].std()),
                       "ebfmi": ebfmi(k.energy)})  # fmt: skip
        print("chain", c, json.dumps(chains[-1]), flush=True)
        keep = tr.sample_sweep >= args.warmup
        n = int(keep.sum())
        draws.append(np.concatenate([tr.samples_path[keep].reshape(n, -1), tr.samples_params[keep]], axis=1))
    names = [f"x{a:02d}(n={n})" for n in range(m + 1) for a in range(problem.D)] + list(problem.model.param_names)
    out = {k: v for k, v in convergence(np.stack(draws), names).items() if not isinstance(v, np.ndarray)}
    out["warnings"] = kernel_warnings("hmc", s.hmc_step, s.hmc_target_accept, [float(k.step[0]) for k in tunings],
                                      accepts, [k.energy for k in tunings])  # fmt: skip
    print(json.dumps({"leapfrog": args.leapfrog, "refresh": args.refresh, "warmup": args.warmup,
                      "record": args.record, "chains": chains, **out}))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
