"""One run of an experiment at a time, and no run that silently changes finished work.

- :func:`acquire` takes the experiment's lock, an OS file lock on
  ``results/<experiment>/.depi.lock`` held by the workflow's main process for its whole
  run. The operating system releases it when that process exits, however it exits
  (SIGKILL, a lost session), so no manual unlock is ever needed; a second run of the
  same experiment stops at once, naming the holder.
- :func:`check_config` compares a run's effective configuration with the one the
  experiment's finished work was produced under (``results/<experiment>/config.yaml``,
  written by :func:`write_config` at the start of every run) and refuses a run that
  would change it, listing the changed keys. Free to change: ``figures``, ``recording``,
  ``run.progress_seconds`` and, upwards, ``run.chains`` and ``seeds.count`` (more chains
  or data sets are new jobs; finished ones are kept).
- :func:`config_files_problem` refuses a ``--configfile`` that names no experiment
  (its results would silently go to the main config's ``results/paper``).
"""

from __future__ import annotations

import fcntl
import os
import socket
import time
from pathlib import Path

import yaml

from depi import provenance, storage
from depi.config import ExperimentConfig

LOCK_NAME = ".depi.lock"
CONFIG_NAME = "config.yaml"
FREE = ("figures", "recording", "run.progress_seconds")
RAISABLE = ("run.chains", "seeds.count")
# The sections each mode's results depend on.
_DEPENDS = {
    "sampling": ("mode", "model", "twin", "action", "sampler", "run", "compare_with"),
    "seeds": ("mode", "model", "twin", "action", "sampler", "run", "compare_with", "seeds"),
    "landscape": ("mode", "model", "twin", "landscape"),
}

_held: dict[str, int] = {}  # lock file -> descriptor, for the life of the process


class ExperimentInUseError(RuntimeError):
    """Another run holds the experiment's lock."""


class ConfigChangedError(ValueError):
    """The effective config would change the experiment's finished work."""


def acquire(results_dir: str | os.PathLike) -> Path:
    """Hold the experiment's lock until this process exits; raise
    :class:`ExperimentInUseError` at once if another process holds it."""
    d = Path(results_dir)
    d.mkdir(parents=True, exist_ok=True)
    path = d / LOCK_NAME
    if str(path.resolve()) in _held:
        return path
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 512, 0).decode(errors="replace").strip() or "another process"
        os.close(fd)
        raise ExperimentInUseError(
            f"{d}: another run of this experiment is in progress ({holder}); wait for it to finish or stop it, "
            f"then run again. Its lock ({path}) is released when that run ends, even if it is killed."
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}, since {time.strftime('%Y-%m-%d %H:%M:%S')}\n"
              .encode(), 0)  # fmt: skip
    _held[str(path.resolve())] = fd
    return path


def config_files_problem(paths) -> str | None:
    """Why the given ``--configfile`` files cannot be used, or None: one of them must set
    ``experiment``, or the results would go to the main config's experiment."""
    paths = [Path(p) for p in paths or []]
    if not paths:
        return None
    for p in paths:
        data = yaml.safe_load(p.read_text()) or {}
        if isinstance(data, dict) and "experiment" in data:
            return None
    names = ", ".join(str(p) for p in paths)
    return (f"experiment: {names} sets no experiment name, so its results would go to the main config's "
            "experiment (results/paper) and mix with it; add 'experiment: <name>' to it")  # fmt: skip


#: Mappings keyed by a model's own names: a --configfile that sets one replaces config.yaml's
#: (not merged into it key by key, as Snakemake merges config files).
MODEL_MAPPINGS = (("model", "bounds"), ("twin", "params"), ("twin", "inputs"))


def replace_model_mappings(config: dict, paths) -> None:
    """In the merged ``config``, each of :data:`MODEL_MAPPINGS` as the last of ``paths``
    that sets it gave it (dropped, back to its default, where a file names a model but not
    the mapping); and a model ``file`` given there drops the inherited ``name`` (and a
    ``name`` given there an inherited ``file``)."""
    for p in paths or []:
        data = yaml.safe_load(Path(p).read_text()) or {}
        if not isinstance(data, dict):
            continue
        model = data.get("model")
        other_model = isinstance(model, dict) and ("file" in model or "name" in model)
        for section, key in MODEL_MAPPINGS:
            given = data.get(section)
            if not isinstance(config.get(section), dict):
                continue
            if isinstance(given, dict) and key in given:
                config[section][key] = given[key]
            elif other_model:  # another model: config.yaml's names are not its names
                config[section].pop(key, None)
        if isinstance(model, dict) and isinstance(config.get("model"), dict):
            if "file" in model and "name" not in model:
                config["model"].pop("name", None)
            if "name" in model and "file" not in model:
                config["model"].pop("file", None)


def overlaid(base: str | os.PathLike, paths) -> dict:
    """The configuration the workflow runs for ``snakemake --configfile <paths>``: each of
    ``paths`` merged over ``base`` (config/config.yaml) key by key, as Snakemake merges a
    --configfile, then :func:`replace_model_mappings`. (For scripts that sample an
    experiment outside the workflow, e.g. the benchmarks, and for tests.)"""

    def deep(a: dict, b: dict) -> dict:
        return {**a, **{k: deep(a[k], v) if isinstance(v, dict) and isinstance(a.get(k), dict) else v
                        for k, v in b.items()}}  # fmt: skip

    config = yaml.safe_load(Path(base).read_text()) or {}
    for p in paths:
        config = deep(config, yaml.safe_load(Path(p).read_text()) or {})
    replace_model_mappings(config, paths)
    return config


def inherited_sections(paths, base: dict) -> list[str]:
    """The top-level sections of the main config that none of ``paths`` sets (they are
    taken from the main config)."""
    given = set()
    for p in paths or []:
        data = yaml.safe_load(Path(p).read_text()) or {}
        given |= set(data) if isinstance(data, dict) else set()
    return [k for k in base if k not in given]


def _relevant(cfg: dict) -> dict:
    sections = _DEPENDS.get(cfg.get("mode"), _DEPENDS["sampling"])
    return {k: v for k, v in provenance.flatten(provenance.canonical(cfg)).items()
            if k.split(".")[0] in sections and not k.startswith(FREE)}  # fmt: skip


def _finished_work(d: Path) -> list[Path]:
    stores = [p.parent for p in d.rglob("zarr.json") if p.parent.suffix == ".zarr" and not p.parent.name.startswith(".")]
    return sorted(stores) + sorted(d.glob("landscape/*.json")) + sorted(d.glob("**/summary.json"))


def _merged(d: Path) -> list[Path]:
    return sorted(d.rglob("posterior.zarr")) + sorted(d.glob("seeds.json")) + sorted(d.glob("landscape.json"))


def check_config(results_dir: str | os.PathLike, cfg: ExperimentConfig) -> None:
    """Refuse a run whose effective config changes what the experiment's finished work
    was produced under (see the module docstring)."""
    d = Path(results_dir)
    previous = d / CONFIG_NAME
    if not previous.exists():
        return
    old = yaml.safe_load(previous.read_text()) or {}
    new = provenance.canonical(cfg.to_dict())
    changes = provenance.changed_keys(_relevant(old), _relevant(new))
    lowered = {}
    for key in RAISABLE:  # raising them only adds jobs; lowering them leaves larger merges standing
        a, b = changes.pop(key, (None, None))
        if isinstance(a, int) and isinstance(b, int) and b < a:
            lowered[key] = (a, b)
    work = _finished_work(d)
    if changes and work:
        raise ConfigChangedError(
            f"{d}: this experiment's finished work ({len(work)} results, e.g. {work[0]}) was produced under another "
            f"configuration ({previous}); changed: {provenance.describe(changes, 'then', 'now')}. "
            f"Use a new experiment name, or delete {d}/ to start over, or restore the old values."
        )
    merged = _merged(d)
    if lowered and merged:
        raise ConfigChangedError(
            f"{d}: {provenance.describe(lowered, 'then', 'now')}: the merged results ({merged[0]}) hold more; "
            f"to reduce them, delete {merged[0]} (the chains are kept), or restore the old value."
        )


def write_config(results_dir: str | os.PathLike, cfg: ExperimentConfig) -> Path:
    """``results/<experiment>/config.yaml``: the effective configuration of this run."""
    d = Path(results_dir)
    path = d / CONFIG_NAME
    text = ("# The effective configuration of the last run of this experiment (all defaults and\n"
            "# overlays applied); the next run is compared with it (depi.guard).\n"
            + yaml.safe_dump(provenance.canonical(cfg.to_dict()), sort_keys=False))  # fmt: skip
    if not path.exists() or path.read_text() != text:
        storage.write_text(path, text)
    return path
