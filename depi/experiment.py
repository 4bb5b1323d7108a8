"""Pipeline functions: the steps of a twin experiment, each a plain function of files.

twin data -> per chain: burn-in (annealing + settling) checkpoint, then recording chunks,
each a checkpoint -> moments merged over chunks and chains -> forecast -> summary.
Each step reads and writes through :mod:`depi.storage`; a step whose output store is
complete is skipped, so an interrupted run resumes from its last finished chunk.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np

from depi import storage
from depi.config import ExperimentConfig
from depi.forecast import forecast
from depi.models import get_model
from depi.moments import Moments, merge_all
from depi.problem import Problem
from depi.sampler import Progress, init_state, sample
from depi.twin import TwinData, make_twin

log = logging.getLogger("depi")


def make_problem(cfg: ExperimentConfig, twin: TwinData) -> Problem:
    model = get_model(cfg.model.name)
    bounds = None
    if cfg.model.bounds:
        unknown = sorted(set(cfg.model.bounds) - set(model.param_names))
        if unknown:
            raise ValueError(f"model.bounds.{unknown[0]}: {model.name} has no such parameter")
        bounds = tuple(tuple(cfg.model.bounds.get(n, b)) for n, b in zip(model.param_names, model.param_bounds))
    a = cfg.action
    return Problem(model, twin.obs, Rm=a.Rm, Rf=a.Rf, measurement=a.measurement, bounds=bounds)


def generate_twin(cfg: ExperimentConfig, out: Path) -> None:
    model = get_model(cfg.model.name)
    t = cfg.twin
    missing = sorted(set(model.param_names) - set(t.params))
    if missing:
        raise ValueError(f"twin.params.{missing[0]}: missing true value")
    params = [float(t.params[n]) for n in model.param_names]
    twin = make_twin(model, cfg.model.D, params, dt=t.dt, m=t.m, m_pred=t.m_pred, spinup_steps=t.spinup_steps,
                     sigma=t.sigma, observed=t.observed, obs_stride=t.obs_stride, seed=t.seed)  # fmt: skip
    storage.save_twin(out, twin, model.name, model.param_names)


def chunk_bounds(cfg: ExperimentConfig) -> list[tuple[int, int]]:
    """Sweep ranges: chunk 0 is the burn-in, chunks 1..N split the recorded sweeps."""
    burn = cfg.sampler.burnin_sweeps
    edges = np.linspace(burn, burn + cfg.run.record_sweeps, cfg.run.chunks + 1).round().astype(int)
    return [(0, burn)] + list(zip(edges[:-1].tolist(), edges[1:].tolist()))


def chain_seed(cfg: ExperimentConfig, chain: int) -> np.random.SeedSequence:
    """Each chain's seed, spawned from the one root seed."""
    return np.random.SeedSequence(cfg.run.seed).spawn(cfg.run.chains)[chain]


def _progress_logger(name: str):
    def report(p: Progress) -> None:
        log.info(
            "%s: sweep %d/%d (%.1f%%), %.0f sweeps/s, accept obs %.2f unobs %.2f params %.2f, beta %.4g, "
            "params %s, A0 %.1f", name, p.sweep, p.stop, 100.0 * p.sweep / p.stop, p.sweeps_per_s,
            *p.accept, p.beta, np.round(p.params, 4).tolist(), p.action,
        )  # fmt: skip

    return report


def run_chunk(cfg: ExperimentConfig, twin_path: Path, chain: int, chunk: int, previous: Path | None,
              out: Path) -> None:  # fmt: skip
    """Advance one chain from ``previous`` (or its initial state) through chunk ``chunk``."""
    problem = make_problem(cfg, storage.load_twin(twin_path))
    start, stop = chunk_bounds(cfg)[chunk]
    if previous is None:
        if chunk != 0:
            raise ValueError(f"chunk: chunk {chunk} needs the previous chunk's checkpoint")
        state = init_state(problem, cfg.sampler, chain_seed(cfg, chain))
    else:
        state, _, _ = storage.load_checkpoint(previous)
    if state.sweep != start:
        raise ValueError(f"{previous}: checkpoint is at sweep {state.sweep}, chunk {chunk} starts at {start}")
    t0 = time.perf_counter()
    trace = sample(problem, cfg.sampler, state, stop - start, progress=_progress_logger(f"chain {chain} chunk {chunk}"))
    info = {"chain": chain, "chunk": chunk, "start": start, "stop": stop, "seconds": time.perf_counter() - t0}
    storage.save_checkpoint(out, state, trace, cfg.sampler, info)


def run_chain(cfg: ExperimentConfig, root: Path, chain: int) -> list[Path]:
    """All chunks of one chain, skipping those whose checkpoint is already complete."""
    twin_path = root / "twin.zarr"
    paths = []
    previous = None
    for k in range(len(chunk_bounds(cfg))):
        out = root / "chains" / f"chain_{chain:02d}" / f"chunk_{k:04d}.zarr"
        try:
            storage.open_complete(out, "checkpoint")
            log.info("chain %d chunk %d: complete, skipped", chain, k)
        except storage.IncompleteStoreError:
            run_chunk(cfg, twin_path, chain, k, previous, out)
        paths.append(out)
        previous = out
    return paths


def reduce(cfg: ExperimentConfig, root: Path, chains: list[list[Path]], wall_seconds: float) -> dict:
    """Merge moments over chains, forecast, and write ``moments.zarr`` and ``summary.json``."""
    twin = storage.load_twin(root / "twin.zarr")
    problem = make_problem(cfg, twin)
    m1, D, K = problem.m + 1, problem.D, problem.K
    finals, ends_x, ends_p, actions, seconds = [], [], [], [], 0.0
    for paths in chains:
        state, _, _ = storage.load_checkpoint(paths[-1])
        finals.append(state.moments)
        for p in paths[1:]:
            _, trace, attrs = storage.load_checkpoint(p)
            ends_x.append(trace.end_x)
            ends_p.append(trace.end_params)
            seconds += attrs["info"].get("seconds", 0.0)
        _, last, _ = storage.load_checkpoint(paths[-1])
        actions.append(float(last.action[-1]) if last.action.size else float("nan"))
    mom: Moments = merge_all(finals)
    mean = mom.mean[: m1 * D].reshape(m1, D)
    rms = mom.rms[: m1 * D].reshape(m1, D)
    steps = twin.truth.shape[0] - m1
    fields = {name: getattr(mom, name)[: m1 * D].reshape(m1, D) for name in ("mean", "rms", "skewness", "kurtosis")}
    fc = None
    if steps > 0:
        fc = forecast(problem.model, np.concatenate(ends_x), np.concatenate(ends_p), problem.dt, steps,
                      mean_x=mean[-1], mean_params=mom.mean[m1 * D:])  # fmt: skip
        fields = {k: np.concatenate([v, fc.field(k)[1:]]) for k, v in fields.items()}
    storage.save_moments(root / "moments.zarr", fields, twin.t, m1, fc.from_mean[1:] if fc else None,
                         {n: (float(mom.mean[m1 * D + k]), float(mom.rms[m1 * D + k]))
                          for k, n in enumerate(problem.model.param_names)})  # fmt: skip
    err = mean - twin.truth[:m1]
    obs = problem.observed
    summary = {
        "experiment": cfg.experiment,
        **{f"{n}_mean": float(mom.mean[m1 * D + k]) for k, n in enumerate(problem.model.param_names)},
        **{f"{n}_sd": float(mom.rms[m1 * D + k]) for k, n in enumerate(problem.model.param_names)},
        **{f"{n}_true": float(twin.params[k]) for k, n in enumerate(problem.model.param_names)},
        "rmse_observed": float(np.sqrt(np.mean(err[:, obs] ** 2))) if obs.any() else None,
        "rmse_unobserved": float(np.sqrt(np.mean(err[:, ~obs] ** 2))) if (~obs).any() else None,
        "coverage_1sigma": float(np.mean(np.abs(err) <= rms)),
        "mean_rms": float(rms.mean()),
        "chains": cfg.run.chains,
        "sweeps_recorded": int(mom.count),
        "final_action_per_chain": actions,
        "sampling_seconds": seconds,
        "wall_seconds": wall_seconds,
    }
    if fc is not None:
        pred = twin.truth[m1:]
        summary["forecast_rmse_ensemble_mean"] = float(np.sqrt(np.mean((fc.field("mean")[1:] - pred) ** 2)))
        summary["forecast_rmse_from_mean"] = float(np.sqrt(np.mean((fc.from_mean[1:] - pred) ** 2)))
    (root / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
