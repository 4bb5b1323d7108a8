"""Compile the kernels the suite runs into Numba's on-disk cache, once, before its workers
start (tests/conftest.py's ``pytest_sessionstart``).

On a fresh checkout nothing is cached, and the suite's first workflow runs (config/test.yaml
in tests/test_workflow.py and tests/test_slurm.py, the tiny configs after them, each with
two or four chains in parallel jobs) and both pytest workers would each compile the same
kernels at the same time: measured at 3dea79a, a third of the suite's test time (3,450 s of
test time cold against 2,260 s with the cache warm). Here each model's kernels compile
once, in two processes side by side (``GROUPS``), by running every kernel entry point the
tests reach on a tiny problem: the workflow's own steps (twin, seeding relaxations, burn-in
and a recording chunk, the chain's summary, the forecast) for each tiny config, and the
in-process tests' kernels (HMC with both integrators, MALA, the block kernel, single-site
Metropolis, the Laplace moves, the tail past the data, float32 factors) on the linear and
Lorenz96 models. Nothing here is asserted: what a kernel computes is the tests' business;
a kernel not warmed here compiles where it is first used, as before.

    python tests/warm.py lorenz96|others
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
import time
from pathlib import Path
from unittest import mock

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))


def tiny_config(name: str):
    """config/<name>.yaml as the workflow runs it (:func:`depi.guard.overlaid`), with one
    chain of a few sweeps and one seeding relaxation."""
    from depi.config import from_dict
    from depi.guard import overlaid

    raw = overlaid(ROOT / "config/config.yaml", [ROOT / "config" / f"{name}.yaml"])
    sampler = raw.setdefault("sampler", {})
    sampler["relax_starts"] = 1
    for key, small in (("anneal_sweeps", 4), ("settle_sweeps", 4), ("hmc_warmup", 8), ("hmc_metric_states", 2)):
        if key in sampler:
            sampler[key] = min(int(sampler[key]), small)
    sampler["thin"] = sampler["end_stride"] = sampler["trace_stride"] = 1
    raw["run"] = {**raw.get("run", {}), "chains": 1, "chunks": 1, "record_sweeps": 4}
    return from_dict(raw)


def workflow_steps(name: str, tmp: Path) -> None:
    """The sampling and reduction steps of config/<name>.yaml's workflow, tiny, in process."""
    from depi import chain, reduce

    cfg = tiny_config(name)
    twin = tmp / f"{name}-twin.zarr"
    chain.twin(cfg, twin)
    burnin, first = tmp / f"{name}-anneal.zarr", tmp / f"{name}-chunk.zarr"
    chain.anneal(cfg, twin, 0, burnin)
    chain.chunk(cfg, twin, 0, 0, burnin, first)
    reduce.chain_summary(cfg, twin, [burnin, first], tmp / f"{name}-chain.json")
    if cfg.twin.m_pred > 0:
        posterior = tmp / f"{name}-posterior.zarr"
        reduce.merge(cfg, twin, [first], ["chain_00"], posterior)
        reduce.forecast(cfg, twin, posterior, [first], tmp / f"{name}-forecast.zarr")


def landscape_steps(name: str, tmp: Path) -> None:
    """The landscape's relaxations (Langevin relaxation of A0), one batch of one window."""
    from depi import chain, landscape

    cfg = tiny_config(name)
    twin = tmp / f"{name}-twin.zarr"
    chain.twin(cfg, twin)
    L = min(len(v) for v in cfg.landscape.observed_sets.values())
    landscape.relax_batch(cfg, twin, L, float(cfg.landscape.Rf[0]), 0, tmp / f"{name}-batch.json")


def kernels_in_process(model: str, D: int, float32: bool) -> None:
    """Every sampling kernel and its variants on a random problem of ``model`` (the
    in-process tests' problems: tests/conftest.py's random_problem)."""
    from conftest import random_problem

    from depi.ess import ess_bulk, rhat
    from depi.kernels import banded
    from depi.problem import Observations, Problem
    from depi.sampler import init_state, sample

    problem = random_problem(model, D, 12, 0, Rf=20.0)
    mask = problem.obs.mask.copy()
    mask[8:] = False  # rows past the last observation: the tail's kernel
    tail = Problem(problem.model, Observations(problem.obs.y, mask, problem.dt), Rm=8.0, Rf=20.0,
                   measurement="gaussian")
    base = dataclasses.replace(tiny_config("test").sampler, relax_ladder=2, relax_transitions=2, hmc_warmup=6)
    # (settings, also on the problem with a tail past the data)
    variants = [({}, True), ({"hmc_integrator": "split"}, False), ({"kernel": "mala"}, False),
                ({"kernel": "blocks"}, False), ({"hmc_param_moves": 1}, False), ({"hmc_metric_states": 2}, False),
                ({"kernel": "metropolis", "burnin": "paper", "anneal_sweeps": 4, "settle_sweeps": 4}, True)]  # fmt: skip
    with mock.patch.object(banded, "FLOAT32_ENTRIES", 0 if float32 else banded.FLOAT32_ENTRIES):
        for over, with_tail in variants:
            settings = dataclasses.replace(base, **over)
            for p in (problem, tail) if with_tail else (problem,):
                state = init_state(p, settings, 0)
                sample(p, settings, state, settings.burnin_sweeps + 4)
    draws = np.random.default_rng(0).normal(size=(2, 50, 3))
    ess_bulk(draws), rhat(draws)


#: Tiny configs not run here, and the warmed config whose kernels they use.
SHARES_KERNELS = {"test-seeds": "test"}  # a seed ensemble of config/test.yaml's experiment

#: What each of the two warming processes compiles (measured cold at 6714e9b: 440 CPU s
#: in all; about equal halves).
GROUPS = {
    "lorenz96": lambda tmp: [workflow_steps("test", tmp), workflow_steps("test-prediction", tmp),
                             workflow_steps("test-lorentzian", tmp), kernels_in_process("lorenz96", 6, False),
                             kernels_in_process("lorenz96", 6, True)],
    "others": lambda tmp: [workflow_steps("test-nakl", tmp), landscape_steps("test-landscape", tmp),
                           kernels_in_process("linear", 6, False), kernels_in_process("linear", 6, True)],
}  # fmt: skip


def main(group: str) -> None:
    if group not in GROUPS:
        raise SystemExit(f"tests/warm.py: group {group!r}: not one of {sorted(GROUPS)}")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        GROUPS[group](Path(tmp))
    print(f"warm {group}: {time.perf_counter() - t0:.1f} s", flush=True)


if __name__ == "__main__":
    main(sys.argv[1])
