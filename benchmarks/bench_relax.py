"""Time per relaxation of the action, D = 20, m = 80 (the paper's Figure 1 setting).

Relaxes from random starts by the gradient flow (BDF on the Numba gradient) and by
L-BFGS-B, with Rm = 50 and Rf = 100, 500, L = 8, and prints seconds per relaxation; the
last line is one JSON object.

    python benchmarks/bench_relax.py [--starts 10]
"""

import argparse
import json

import numpy as np

from depi.config import TwinConfig
from depi.models import get_model
from depi.problem import Problem, random_start
from depi.relax import relax
from depi.twin import make_twin


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=10)
    args = ap.parse_args()
    model = get_model("lorenz96")
    paper = TwinConfig()  # the paper's twin, without the prediction window
    twin = make_twin(model, 20, [paper.params["f"]], dt=paper.dt, m=paper.m, m_pred=0,
                     spinup_steps=paper.spinup_steps, sigma=paper.sigma, observed=paper.observed,
                     obs_stride=paper.obs_stride, seed=paper.seed, obs_until=None, x0=None,
                     inputs=None)  # fmt: skip
    out = {}
    for Rf in (100.0, 500.0):
        problem = Problem(model, twin.obs, Rm=50.0, Rf=Rf, measurement="gaussian")
        relax(problem, *random_start(problem, np.random.default_rng(0)), "lbfgs")  # compile / load kernels
        for method in ("flow", "lbfgs"):
            runs = [relax(problem, *random_start(problem, np.random.default_rng([7, i])), method)
                    for i in range(args.starts)]  # fmt: skip
            seconds = [r.seconds for r in runs]
            key = f"{method}_Rf{Rf:g}"
            out[key] = {"mean_s": float(np.mean(seconds)), "median_s": float(np.median(seconds)),
                        "max_s": float(np.max(seconds)), "mean_evaluations": float(np.mean([r.evaluations for r in runs]))}  # fmt: skip
            print(f"{key:12s} {out[key]['mean_s']:.2f} s per relaxation (median {out[key]['median_s']:.2f}, "
                  f"max {out[key]['max_s']:.2f}), {out[key]['mean_evaluations']:.0f} gradient evaluations", flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
