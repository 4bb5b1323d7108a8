"""What an experiment's config implies, before anything runs: the problem it poses, the
chunks and seeds of its chains, and the fingerprints that say what a result depends on.

Every step checks what it reads against these fingerprints: the twin data against the
twin settings and the model (:func:`twin_fingerprint`), every checkpoint, merged
posterior, forecast and summary against the chain fingerprint (:func:`fingerprint`), the
landscape's relaxations against :func:`landscape_fingerprint`; so a result made under
another configuration is refused by name, never merged or continued.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

from depi import provenance, storage
from depi.config import ExperimentConfig
from depi.problem import Observations, Problem
from depi.twin import TwinData, make_twin

__all__ = ["chain_seed", "chunk_bounds", "experiment_data", "file_data", "fingerprint", "landscape_fingerprint",
           "load_data", "make_problem", "model_fingerprint", "twin_data", "twin_fingerprint"]  # fmt: skip


def make_problem(cfg: ExperimentConfig, data: TwinData) -> Problem:
    """The sampling problem: the configured model (with its configured bounds) on the
    data's observations and known inputs, at the action's Rm, Rf and measurement."""
    a = cfg.action
    D = data.obs.D
    return Problem(cfg.model.model, data.obs, Rm=a.Rm_per_component(np.flatnonzero(data.obs.mask.any(axis=0)), D),
                   Rf=a.Rf, measurement=a.measurement, bounds=tuple(cfg.model.param_bounds.values()),
                   inputs=data.inputs[: data.obs.m + 1])  # fmt: skip


def twin_data(cfg: ExperimentConfig, **overrides) -> TwinData:
    """The twin data the config's ``twin`` section (with ``overrides`` of its fields,
    e.g. ``m_pred=0``) generates for its model."""
    model = cfg.model.model
    t = dataclasses.replace(cfg.twin, **overrides)
    return make_twin(model, cfg.model.D, [float(t.params[n]) for n in model.param_names], dt=t.dt, m=t.m,
                     m_pred=t.m_pred, spinup_steps=t.spinup_steps, sigma=t.sigma, observed=t.observed,
                     obs_stride=t.obs_stride, seed=t.seed, obs_until=t.obs_until, x0=t.x0,
                     inputs=t.inputs)  # fmt: skip


def file_data(cfg: ExperimentConfig) -> TwinData:
    """The data of ``data.observations``: rows 0..m are the window, the last ``m_pred``
    rows the prediction window (inputs only: their observations are held out). No truth."""
    f = cfg.data_file()
    m = cfg.m
    obs = Observations(y=f.y[: m + 1], mask=f.mask[: m + 1], dt=f.dt, t0=f.t0)
    return TwinData(truth=None, params=None, obs=obs, inputs=f.inputs)


def experiment_data(cfg: ExperimentConfig) -> TwinData:
    """The experiment's data: its twin, or the observations of its data file."""
    return twin_data(cfg) if cfg.data.observations is None else file_data(cfg)


def chunk_bounds(cfg: ExperimentConfig) -> list[tuple[int, int]]:
    """Sweep ranges of the recording chunks 0..N-1 (the burn-in is [0, burnin))."""
    burn = cfg.sampler.burnin_sweeps
    edges = np.linspace(burn, burn + cfg.run.record_sweeps, cfg.run.chunks + 1).round().astype(int)
    return list(zip(edges[:-1].tolist(), edges[1:].tolist()))


def chain_seed(cfg: ExperimentConfig, chain: int) -> np.random.SeedSequence:
    """Chain ``chain``'s seed, spawned from the root seed (independent of how many chains)."""
    return np.random.SeedSequence(cfg.run.seed).spawn(chain + 1)[chain]


def model_fingerprint(cfg: ExperimentConfig) -> dict:
    """The model as configured, with the hash of the file that defines it."""
    model = cfg.model.model
    return {**cfg.to_dict()["model"], "source_sha256": provenance.source_digest(
        model.module or sys.modules.get(model.component.py_func.__module__))}  # fmt: skip


def twin_fingerprint(cfg: ExperimentConfig) -> dict:
    """What the experiment's data depend on: the twin settings, or the data file (its
    content's hash)."""
    d = cfg.to_dict()
    if cfg.data.observations is None:
        return {"layout": storage.LAYOUT_VERSION, "model": model_fingerprint(cfg), "twin": d["twin"]}
    return {"layout": storage.LAYOUT_VERSION, "model": model_fingerprint(cfg), "data": d["data"],
            "file_sha256": provenance.file_digest(cfg.data.observations)}  # fmt: skip


def fingerprint(cfg: ExperimentConfig, data_digest: str) -> dict:
    """What a chain's trajectory (and every result reduced from it) depends on: the
    model and its file, the twin settings and the data's digest, the action, the
    sampler settings, the root seed, the storage layout (not chunking, chain count,
    figures or recordings)."""
    d = cfg.to_dict()
    source = d["twin"] if cfg.data.observations is None else d["data"]
    return {"layout": storage.LAYOUT_VERSION, "model": model_fingerprint(cfg), "twin": source,
            "data": data_digest, "action": d["action"], "sampler": d["sampler"], "seed": cfg.run.seed}  # fmt: skip


def landscape_fingerprint(cfg: ExperimentConfig, data_digest: str) -> dict:
    """What the landscape's relaxations depend on."""
    d = cfg.to_dict()
    return {"layout": storage.LAYOUT_VERSION, "model": model_fingerprint(cfg), "twin": d["twin"], "data": data_digest,
            "landscape": d["landscape"]}  # fmt: skip


def load_data(cfg: ExperimentConfig, twin_path: Path) -> tuple[TwinData, dict]:
    """The twin data, checked against this config, and the fingerprint of what is
    sampled from them."""
    data = storage.load_twin(twin_path, expect=twin_fingerprint(cfg))
    return data, fingerprint(cfg, storage.data_digest(data.obs, data.inputs))
