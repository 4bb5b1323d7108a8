"""The action landscape: relax A0 from many random starts and count the minima reached.

The paper's Figure 1: for L observed components, A0(X_final) of 100 relaxations
(:func:`depi.relax.relax`) from random paths. If the lowest minimum is far below all
others, L observations are enough for the path integral to be dominated by one basin.

The workflow's steps: :func:`relax_batch` relaxes one batch of starts for one (L, Rf);
:func:`landscape_summary` counts the minima per (L, Rf) into ``landscape.json`` and
draws the figure.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from depi import plots, provenance, storage
from depi.config import ExperimentConfig
from depi.experiment import landscape_fingerprint, twin_fingerprint
from depi.models import get_model
from depi.problem import Observations, Problem, random_start
from depi.relax import relax
from depi.twin import TwinData

__all__ = ["batch_starts", "distinct_minima", "fraction_at_lowest", "landscape_problem", "landscape_summary",
           "relax_batch"]  # fmt: skip

log = logging.getLogger("depi")


def distinct_minima(actions, atol: float = 0.01, rtol: float = 1e-6) -> int:
    """Number of distinct values among final actions: sorted, a gap larger than
    ``atol + rtol |A|`` starts a new minimum."""
    a = np.sort(np.asarray(actions, dtype=float))
    if a.size == 0:
        return 0
    return int(1 + np.sum(np.diff(a) > atol + rtol * np.abs(a[1:])))


def fraction_at_lowest(actions, atol: float = 0.01, rtol: float = 1e-6) -> float:
    a = np.asarray(actions, dtype=float)
    lowest = a.min()
    return float(np.mean(a - lowest <= atol + rtol * abs(lowest)))


def landscape_problem(cfg: ExperimentConfig, data: TwinData, L: int, Rf: float) -> Problem:
    """The twin's data restricted to the observed set of size L, at the landscape's Rm, Rf."""
    sets = cfg.landscape.observed_sets
    if str(L) not in sets:
        raise ValueError(f"landscape.observed_sets: no set for L = {L} (have {sorted(sets, key=int)})")
    comps = np.asarray(sets[str(L)], dtype=int)
    if comps.size != L:
        raise ValueError(f"landscape.observed_sets.{L}: has {comps.size} components, not {L}")
    missing = [int(c) for c in comps if not data.obs.mask[:, c].any()]
    if missing:
        raise ValueError(f"landscape.observed_sets.{L}: components {missing} are not in twin.observed")
    mask = np.zeros_like(data.obs.mask)
    mask[:, comps] = data.obs.mask[:, comps]
    obs = Observations(y=np.where(mask, data.obs.y, np.nan), mask=mask, dt=data.obs.dt, t0=data.obs.t0)
    model = get_model(cfg.model.name)
    return Problem(model, obs, Rm=cfg.landscape.Rm, Rf=float(Rf), measurement="gaussian",
                   bounds=tuple(cfg.model.param_bounds.values()))


def batch_starts(cfg: ExperimentConfig, batch: int) -> range:
    """The starts of batch ``batch``: landscape.starts split into landscape.batches."""
    edges = np.linspace(0, cfg.landscape.starts, cfg.landscape.batches + 1).round().astype(int)
    return range(int(edges[batch]), int(edges[batch + 1]))


def relax_batch(cfg: ExperimentConfig, twin_path: Path, L: int, Rf: float, batch: int, out: Path) -> None:
    """Relax A0 from the random starts of one batch; start i is drawn from seed
    (landscape.seed, i), the same for every L and Rf."""
    data = storage.load_twin(twin_path, expect=twin_fingerprint(cfg))
    problem = landscape_problem(cfg, data, L, Rf)
    records = []
    for i in batch_starts(cfg, batch):
        path, params = random_start(problem, np.random.default_rng([cfg.landscape.seed, i]))
        r = relax(problem, path, params, method=cfg.landscape.method, gtol=cfg.landscape.gtol)
        records.append({"start": i, "action": r.action, "gradient_norm": r.gradient_norm,
                        "evaluations": r.evaluations, "seconds": r.seconds,
                        "params": r.params.tolist()})  # fmt: skip
        log.info("L=%d Rf=%g start %d: A0 = %.3f (|grad| %.2g, %d evaluations, %.2f s)", L, Rf, i, r.action,
                 r.gradient_norm, r.evaluations, r.seconds)  # fmt: skip
    storage.write_text(out, json.dumps({"fingerprint": landscape_fingerprint(cfg, storage.data_digest(data.obs)),
                                        "L": L, "Rf": Rf, "batch": batch, "relaxations": records}, indent=1) + "\n")


def _batch_records(cfg: ExperimentConfig, path: Path, L: int, Rf: float, expect: dict) -> list[dict]:
    """The relaxations of one batch file, checked against this config and (L, Rf)."""
    batch = json.loads(Path(path).read_text())
    provenance.check(path, batch.get("fingerprint"), expect)
    if (batch["L"], float(batch["Rf"])) != (L, float(Rf)):
        raise ValueError(f"{path}: holds L = {batch['L']}, Rf = {batch['Rf']}, not L = {L}, Rf = {Rf}")
    return batch["relaxations"]


def landscape_summary(cfg: ExperimentConfig, twin_path: Path, groups: list, out: Path, figure_out: Path) -> None:
    """``landscape.json``: per (L, Rf) the final actions, distinct minima and the fraction
    of starts at the lowest, and the fingerprint of what produced them; and the figure
    (one panel per Rf).

    ``groups``: one ``(L, Rf, batch files)`` per (L, Rf), as the workflow made them."""
    batches = {}
    for L, Rf, paths in groups:
        if (int(L), float(Rf)) in batches:
            raise ValueError(f"groups: L = {L}, Rf = {Rf} given twice")
        batches[int(L), float(Rf)] = list(paths)
    tol = cfg.landscape.action_atol
    data = storage.load_twin(twin_path, expect=twin_fingerprint(cfg))
    fp = landscape_fingerprint(cfg, storage.data_digest(data.obs))
    records = []
    for (L, Rf), paths in sorted(batches.items()):
        runs = sorted((r for p in paths for r in _batch_records(cfg, p, L, Rf, fp)), key=lambda r: r["start"])
        actions = [r["action"] for r in runs]
        records.append({
            "L": L, "Rf": Rf, "Rm": cfg.landscape.Rm, "final_actions": actions,
            "distinct_minima": distinct_minima(actions, atol=tol),
            "fraction_at_lowest": fraction_at_lowest(actions, atol=tol),
            "lowest_action": min(actions),
            "seconds_per_relaxation": float(np.mean([r["seconds"] for r in runs])),
            "method": cfg.landscape.method,
            "fingerprint": fp,
        })  # fmt: skip
        log.info("L=%d Rf=%g: %d distinct minima, %.0f%% of starts at the lowest (%.2f)", L, Rf,
                 records[-1]["distinct_minima"], 100 * records[-1]["fraction_at_lowest"], min(actions))  # fmt: skip
    storage.write_text(out, json.dumps(records, indent=1) + "\n")
    plots.landscape_figure(records, cfg.landscape.Rm, figure_out)
