"""The on-disk layout: every zarr store depi writes or reads is defined here.

Stores are zarr format 3 groups with attribute ``depi_layout`` (the version below) and
``kind``. Arrays carry ``dimension_names`` (``time``, ``component``, ``parameter``,
``sample``, ...) so xarray can open them with labelled dimensions.

Writes are atomic: a store is written into a temporary directory beside its target,
the attribute ``complete = true`` is set last, and the directory is renamed into place.
Readers refuse a store without ``complete``, so a killed writer never leaves something
that passes for a finished store.

Kinds
-----
``twin``
    ``truth (time_all, component)``, ``y (time, component)``, ``mask (time, component)``,
    ``true_params (parameter,)``; attrs ``dt``, ``t0``, ``model``, ``param_names``.
``observations``
    ``y``, ``mask``; attrs ``dt``, ``t0`` (real data given instead of a twin).
``accumulators``, ``forecast``, ``moments``
    Merged moment sums, the RK4 forecast, the reported moments: see their writers.
``checkpoint``
    The chain state: ``path``, ``params``, ``step_path``, ``step_params``,
    ``accepted_path``, ``accepted_params``, ``accept_window``, ``moments_mean``,
    ``moments_m2``, ``moments_m3``, ``moments_m4`` (site = flattened (time, component)
    then parameters); attrs ``sweep``, ``beta`` (of the last sweep done), ``rng_state``, ``moments_count``, ``settings``,
    ``problem``. Group ``trace``: the :class:`depi.sampler.Trace` arrays of the run that
    produced it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import uuid
from pathlib import Path

import numpy as np
import zarr

from depi.moments import Moments
from depi.problem import Observations
from depi.sampler import ChainState, SamplerSettings, Trace
from depi.twin import TwinData

LAYOUT_VERSION = 1

_STATE_ARRAYS = {
    "path": ("time", "component"),
    "params": ("parameter",),
    "step_path": ("time", "component"),
    "step_params": ("parameter",),
    "accepted_path": ("time", "component"),
    "accepted_params": ("parameter",),
    "accept_window": ("counter",),
    "hmc_step": ("scalar",),
    "hmc_accepted": ("scalar",),
    "precond_band": ("site", "band"),
    "precond_border": ("site_or_parameter", "parameter"),
    "relax_actions": ("relaxation",),
}
_MOMENT_ARRAYS = ("mean", "m2", "m3", "m4")
_TRACE_DIMS = {
    "sample_sweep": ("sample",),
    "samples_path": ("sample", "time", "component"),
    "samples_params": ("sample", "parameter"),
    "end_sweep": ("end",),
    "end_x": ("end", "component"),
    "end_params": ("end", "parameter"),
    "trace_sweep": ("trace",),
    "beta": ("trace",),
    "action_meas": ("trace",),
    "action_model": ("trace",),
    "accept": ("trace", "accept_class"),
    "params": ("trace", "parameter"),
    "snap_sweep": ("snapshot",),
    "snap_path": ("snapshot", "time", "component"),
    "snap_params": ("snapshot", "parameter"),
    "mom_sweep": ("refresh",),
    "mom_mean": ("refresh", "time", "component"),
    "mom_rms": ("refresh", "time", "component"),
}


def marker(path) -> str:
    """The file that stands for a store in a workflow: its ``zarr.json``, which an atomic
    write puts in place last, with the store (Snakemake tracks files, not stores)."""
    return f"{path}/zarr.json"


def store_of(path) -> Path:
    """The store a :func:`marker` (or the store path itself) names."""
    path = Path(path)
    return path.parent if path.name == "zarr.json" else path


class IncompleteStoreError(ValueError):
    """A store is missing, of another kind, or was never marked complete."""


@contextlib.contextmanager
def atomic_group(target: str | os.PathLike, kind: str, attrs: dict | None = None):
    """Yield a zarr group in a temporary directory; on success mark it complete and
    rename it to ``target`` (replacing an existing one). On error nothing is left."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    for stale in target.parent.glob(f".{target.name}.tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)  # left by a killed writer
    tmp = target.with_name(f".{target.name}.tmp-{uuid.uuid4().hex[:8]}")
    try:
        group = zarr.open_group(tmp, mode="w", zarr_format=3)
        group.attrs.update({"depi_layout": LAYOUT_VERSION, "kind": kind, "complete": False, **(attrs or {})})
        yield group
        group.attrs["complete"] = True
        if target.exists():
            old = target.with_name(f".{target.name}.old-{uuid.uuid4().hex[:8]}")
            os.replace(target, old)
            os.replace(tmp, target)
            shutil.rmtree(old)
        else:
            os.replace(tmp, target)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


def open_complete(path: str | os.PathLike, kind: str) -> zarr.Group:
    """Open a finished store of ``kind`` for reading; refuse anything else."""
    path = Path(path)
    if not path.exists():
        raise IncompleteStoreError(f"{path}: no such store")
    try:
        group = zarr.open_group(path, mode="r")
    except Exception as exc:  # zarr raises several types for a broken store
        raise IncompleteStoreError(f"{path}: not a readable zarr group ({exc})") from exc
    attrs = group.attrs.asdict()
    if attrs.get("depi_layout") != LAYOUT_VERSION:
        raise IncompleteStoreError(f"{path}: layout version {attrs.get('depi_layout')!r}, expected {LAYOUT_VERSION}")
    if attrs.get("kind") != kind:
        raise IncompleteStoreError(f"{path}: a {attrs.get('kind')!r} store, expected {kind!r}")
    if attrs.get("complete") is not True:
        raise IncompleteStoreError(f"{path}: not marked complete (a writer was interrupted)")
    return group


def write_array(group: zarr.Group, name: str, data, dims: tuple[str, ...]) -> None:
    data = np.asarray(data)
    if data.ndim != len(dims):
        raise ValueError(f"{name}: {data.ndim}-d array for dimensions {dims}")
    group.create_array(name, data=data, dimension_names=dims, overwrite=True)


# Twin data and observations --------------------------------------------------------------
def save_twin(path, twin: TwinData, model_name: str, param_names, started: float | None = None) -> None:
    """``started``: the experiment's start (Unix time), for its wall time."""
    attrs = {"dt": twin.obs.dt, "t0": twin.obs.t0, "model": model_name, "param_names": list(param_names),
             "started": started}  # fmt: skip
    with atomic_group(path, "twin", attrs) as g:
        write_array(g, "truth", twin.truth, ("time_all", "component"))
        write_array(g, "y", twin.obs.y, ("time", "component"))
        write_array(g, "mask", twin.obs.mask, ("time", "component"))
        write_array(g, "true_params", twin.params, ("parameter",))


def load_twin(path) -> TwinData:
    g = open_complete(path, "twin")
    obs = Observations(y=g["y"][...], mask=g["mask"][...], dt=g.attrs["dt"], t0=g.attrs["t0"])
    return TwinData(truth=g["truth"][...], params=g["true_params"][...], obs=obs)


def load_twin_attrs(path) -> dict:
    return open_complete(path, "twin").attrs.asdict()


def save_observations(path, obs: Observations) -> None:
    with atomic_group(path, "observations", {"dt": obs.dt, "t0": obs.t0}) as g:
        write_array(g, "y", obs.y, ("time", "component"))
        write_array(g, "mask", obs.mask, ("time", "component"))


def load_observations(path) -> Observations:
    """Observations from an ``observations`` or a ``twin`` store."""
    try:
        return load_twin(path).obs
    except IncompleteStoreError:
        g = open_complete(path, "observations")
        return Observations(y=g["y"][...], mask=g["mask"][...], dt=g.attrs["dt"], t0=g.attrs["t0"])


# Chain checkpoints ----------------------------------------------------------------------
def save_checkpoint(path, state: ChainState, trace: Trace, settings: SamplerSettings, info: dict | None = None):
    """Write the chain state after a run of sweeps, with that run's trace."""
    attrs = {
        "sweep": int(state.sweep),
        "beta": settings.beta(state.sweep - 1) if state.sweep > 0 else float(settings.beta0),
        "rng_state": state.rng_state,
        "moments_count": int(state.moments.count),
        "settings": dataclasses.asdict(settings),
        "info": info or {},
    }
    with atomic_group(path, "checkpoint", attrs) as g:
        for name, dims in _STATE_ARRAYS.items():
            write_array(g, name, getattr(state, name), dims)
        for name in _MOMENT_ARRAYS:
            write_array(g, f"moments_{name}", getattr(state.moments, name), ("site",))
        tg = g.create_group("trace")
        for name, dims in _TRACE_DIMS.items():
            write_array(tg, name, getattr(trace, name), dims)


def load_checkpoint_info(path) -> dict:
    """The ``info`` attribute of a complete checkpoint, without reading its arrays."""
    return open_complete(path, "checkpoint").attrs["info"]


def load_checkpoint(path) -> tuple[ChainState, Trace, dict]:
    """(state, trace, attributes) of a complete checkpoint."""
    g = open_complete(path, "checkpoint")
    attrs = g.attrs.asdict()
    missing = [name for name in _STATE_ARRAYS if name not in g]
    if missing:
        raise ValueError(f"{path}: no {missing[0]!r} array: written by an older depi; delete it (or the "
                         "experiment's results) or use a new experiment name")  # fmt: skip
    moments = Moments(int(attrs["moments_count"]), *(g[f"moments_{n}"][...] for n in _MOMENT_ARRAYS))
    state = ChainState(
        **{name: g[name][...] for name in _STATE_ARRAYS},
        sweep=int(attrs["sweep"]),
        rng_state=attrs["rng_state"],
        moments=moments,
    )
    tg = g["trace"]
    trace = Trace(**{name: tg[name][...] for name in _TRACE_DIMS})
    return state, trace, attrs


# Merged accumulators and forecasts -------------------------------------------------------------
def save_accumulators(path, mom: Moments, m1: int, D: int, param_names) -> None:
    """``posterior.zarr``: merged accumulators over sites (time x component, then parameters)."""
    attrs = {"count": int(mom.count), "m1": int(m1), "D": int(D), "param_names": list(param_names)}
    with atomic_group(path, "accumulators", attrs) as g:
        for name in _MOMENT_ARRAYS:
            write_array(g, name, getattr(mom, name), ("site",))


def load_accumulators(path) -> Moments:
    g = open_complete(path, "accumulators")
    return Moments(int(g.attrs["count"]), *(g[n][...] for n in _MOMENT_ARRAYS))


def save_forecast(path, fc, t) -> None:
    """``forecast.zarr``: ensemble ``mean``, ``rms``, ``skewness``, ``kurtosis`` and
    ``from_mean`` as (time_pred, component) from t_m on, and ``time_pred``."""
    with atomic_group(path, "forecast", {"members": int(fc.ensemble.shape[0])}) as g:
        for name in ("mean", "rms", "skewness", "kurtosis"):
            write_array(g, name, fc.field(name), ("time_pred", "component"))
        write_array(g, "from_mean", fc.from_mean, ("time_pred", "component"))
        write_array(g, "time_pred", t[: fc.from_mean.shape[0]], ("time_pred",))


def load_forecast(path) -> dict:
    g = open_complete(path, "forecast")
    return {n: g[n][...] for n in ("mean", "rms", "skewness", "kurtosis", "from_mean", "time_pred")}


# Reduced results ---------------------------------------------------------------------------
MOMENT_FIELDS = ("mean", "rms", "skewness", "kurtosis")


def save_moments(path, fields: dict, t: np.ndarray, m1: int, from_mean: np.ndarray | None, params: dict,
                 observed_until: int | None = None) -> None:  # fmt: skip
    """``moments.zarr``: ``mean``, ``rms``, ``skewness``, ``kurtosis`` of shape (time,
    component) over the sampled window (path-integral moments, n < ``m1``) and the
    prediction window (RK4 ensemble); ``time``; ``forecast_from_mean (time_pred,
    component)``; attrs ``assimilation_steps`` (= m + 1), ``observed_until`` (the last n
    with data) and ``params`` (name -> [mean, sd])."""
    attrs = {"assimilation_steps": int(m1), "params": {k: [float(a), float(b)] for k, (a, b) in params.items()},
             "observed_until": int(m1 - 1 if observed_until is None else observed_until)}  # fmt: skip
    with atomic_group(path, "moments", attrs) as g:
        for name in MOMENT_FIELDS:
            write_array(g, name, fields[name], ("time", "component"))
        write_array(g, "time", t[: fields["mean"].shape[0]], ("time",))
        if from_mean is not None:
            write_array(g, "forecast_from_mean", from_mean, ("time_pred", "component"))


def load_moments(path) -> dict:
    g = open_complete(path, "moments")
    out = {name: g[name][...] for name in (*MOMENT_FIELDS, "time")}
    if "forecast_from_mean" in g:
        out["forecast_from_mean"] = g["forecast_from_mean"][...]
    out.update(g.attrs.asdict())
    return out
