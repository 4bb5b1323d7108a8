"""The on-disk layout: every zarr store depi writes or reads is defined here.

Stores are zarr format 3 groups with attribute ``depi_layout`` (the version below) and
``kind``. Arrays carry ``dimension_names`` (``time``, ``component``, ``parameter``,
``sample``, ...) so xarray can open them with labelled dimensions.

Writes are atomic: a store is written into a temporary directory beside its target,
then its attributes get ``manifest`` (every file's relative path, size and SHA-256),
``attrs_sha256`` (a digest of the other attributes) and ``complete = true``, written
last, and the directory is moved into place (swapped atomically with an existing one
where the filesystem allows). One writer at a time per store: an OS lock on
``.NAME.lock`` beside it, held during the write and released when the writer exits,
even by SIGKILL; leftovers of a killed writer (``.NAME.tmp-*``, ``.NAME.old-*``) are
removed only by a writer that holds that lock.

Every read is verified: readers refuse a store without ``complete``, and one whose files
are missing, of another size or checksum, or joined by files not in its manifest, or
whose attributes were altered (:class:`DamagedStoreError`, naming the store and the
file); zarr and codec errors while reading an array are turned into the same error.
Every store records ``fingerprint``, what produced it (see :mod:`depi.provenance`), and
loaders given ``expect`` refuse a store written under another one.

Kinds
-----
``twin``
    The experiment's data (a twin, or observations read from a file): ``y (time,
    component)``, ``mask (time, component)``; ``inputs (time_all, input)`` if the model
    has known inputs; ``truth (time_all, component)`` and ``true_params (parameter,)``
    for a twin only; attrs ``dt``, ``t0``, ``steps`` (m + m_pred), ``has_truth``,
    ``model``, ``param_names``, ``input_names``, ``source`` (``twin`` or the data file).
``observations``
    ``y``, ``mask``; attrs ``dt``, ``t0`` (real data given instead of a twin).
``accumulators``, ``forecast``, ``moments``
    Merged moment sums, the RK4 forecast, the reported moments: see their writers.
``checkpoint``
    The chain state: ``path``, ``params``, ``accept_window``, ``relax_actions``,
    ``moments_mean``, ``moments_m2``, ``moments_m3``, ``moments_m4`` (site = flattened
    (time, component) then parameters); group ``kernel/<name>`` per scheduled kernel:
    its ``State`` arrays with the dimension names its module declares (``DIMS``);
    attrs ``sweep``, ``beta`` (of the last sweep done), ``rng_state``,
    ``moments_count``, ``settings``, ``kernels`` (their names, in schedule order),
    ``info``. Group ``trace``: the :class:`depi.sampler.Trace` arrays of the run that
    produced it. The burn-in's checkpoint of a chain seeded by relaxations with
    recordings on also has group ``seeding`` (the :class:`depi.burnin.Seeding` arrays
    ``beta (step)``, ``path (relaxation, step, time, component)``, ``params
    (relaxation, step, parameter)``, ``action (relaxation, step)``) and attrs
    ``seeding_winner`` and ``seeding_splice`` (the spliced relaxation's row, -1 for none;
    absent in older checkpoints: -1); it is optional, so checkpoints without it stay readable.

Not a zarr store: ``draws.nc``, the thinned draws as ArviZ InferenceData (netCDF4, one
file), built by :mod:`depi.draws` and written atomically by :func:`save_draws`.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import dataclasses
import errno
import fcntl
import hashlib
import json
import os
import shutil
import uuid
from pathlib import Path

import numpy as np
import zarr
import zarr.core.sync

from depi import provenance
from depi.burnin import Seeding
from depi.kernels import KERNELS
from depi.moments import Moments
from depi.problem import Observations
from depi.sampler import ChainState, SamplerSettings, Trace
from depi.twin import TwinData

#: What each layout version changed (named when a store of another version is refused).
LAYOUT_CHANGES = {
    2: "fingerprints in every store, a manifest of every file (size, SHA-256) and a digest of the attributes, "
       "verified on every read",
    3: "each kernel's own state in its checkpoint group kernel/<name> (was: step_path, hmc_step, precond_band, "
       "... beside the path)",
    4: "the data store holds the known inputs and may hold no truth (observations from a file); attrs steps, "
       "has_truth, input_names, source",
    5: "a gradient kernel's checkpoint state holds running sums of the Hamiltonian over the recorded transitions "
       "(kernel/<name>/energy, for E-BFMI)",
    6: "the trace holds each thinned sample's energy H and divergence flag (trace/sample_energy, "
       "trace/sample_diverging; NaN and False for Metropolis)",
    7: "a gradient kernel's checkpoint state holds the warm-up's running sum of Gauss-Newton Hessians "
       "(kernel/<name>/metric_band, metric_border, metric_count; hmc_metric_states)",
    8: "a gradient kernel's checkpoint state holds its dual averaging of the step (kernel/<name>/dual; "
       "hmc_adaptation)",
    9: "a gradient kernel's checkpoint state holds the split integrator's centre (kernel/<name>/centre, "
       "metric_centre; hmc_integrator)",
    10: "kernel hmc's checkpoint state holds its Laplace moves' proposal (kernel/hmc/move_factor, move_tune, "
        "move_mean, move_m2; hmc_param_moves)",
    11: "kernel hmc's Laplace moves' proposal is made once from the Laplace marginal, its scale averaged "
        "(kernel/hmc/move_tune: 7 entries, was 8; move_mean and move_m2 gone)",
}
LAYOUT_VERSION = max(LAYOUT_CHANGES)

_STATE_ARRAYS = {
    "path": ("time", "component"),
    "params": ("parameter",),
    "accept_window": ("counter",),
    "relax_actions": ("relaxation",),
}
_MOMENT_ARRAYS = ("mean", "m2", "m3", "m4")
_TRACE_DIMS = {
    "sample_sweep": ("sample",),
    "samples_path": ("sample", "time", "component"),
    "samples_params": ("sample", "parameter"),
    "sample_energy": ("sample",),
    "sample_diverging": ("sample",),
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
_SEEDING_DIMS = {
    "beta": ("step",),
    "path": ("relaxation", "step", "time", "component"),
    "params": ("relaxation", "step", "parameter"),
    "action": ("relaxation", "step"),
}
_OWN_ATTRS = ("manifest", "attrs_sha256")  # written last, not covered by the attribute digest
_ADVICE = "delete it and run again to recompute it"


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


class DamagedStoreError(IncompleteStoreError):
    """A complete store whose files are missing, truncated, altered or unreadable."""


class ConcurrentWriteError(RuntimeError):
    """Another writer holds the store being written."""


# Files and their checksums ------------------------------------------------------------------
def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _files(root: Path) -> list[str]:
    """Every file under a store, relative, except the root ``zarr.json`` (which holds the
    manifest)."""
    out = []
    for dirpath, _, names in os.walk(root):
        for name in names:
            rel = (Path(dirpath) / name).relative_to(root).as_posix()
            if rel != "zarr.json":
                out.append(rel)
    return sorted(out)


def manifest(root: Path) -> dict[str, list]:
    """``{relative path: [size in bytes, SHA-256]}`` of every file of a store."""
    return {rel: [(root / rel).stat().st_size, _sha256(root / rel)] for rel in _files(root)}


def _attrs_digest(attrs: dict) -> str:
    return provenance.digest({k: v for k, v in attrs.items() if k not in _OWN_ATTRS})


def verify(path: str | os.PathLike, attrs: dict | None = None) -> None:
    """Check a complete store against the manifest it was marked complete with: every
    file present, of its size and SHA-256, no other file, and the attributes unaltered.
    Raise :class:`DamagedStoreError` naming the store and the file."""
    path = Path(path)
    if attrs is None:
        attrs = _open(path).attrs.asdict()
    listed = attrs.get("manifest")
    if not isinstance(listed, dict):
        raise DamagedStoreError(f"{path}: no manifest of its files; {_ADVICE}")
    if attrs.get("attrs_sha256") != _attrs_digest(attrs):
        raise DamagedStoreError(f"{path}: zarr.json: its attributes were altered after it was written; {_ADVICE}")
    for rel, (size, sha) in listed.items():
        f = path / rel
        if not f.is_file():
            raise DamagedStoreError(f"{path}: {rel}: missing; {_ADVICE}")
        actual = f.stat().st_size
        if actual != size:
            raise DamagedStoreError(f"{path}: {rel}: {actual} bytes, written with {size} (truncated or "
                                    f"altered); {_ADVICE}")  # fmt: skip
        if _sha256(f) != sha:
            raise DamagedStoreError(f"{path}: {rel}: checksum differs from the one written (altered); {_ADVICE}")
    extra = sorted(set(_files(path)) - set(listed))
    if extra:
        raise DamagedStoreError(f"{path}: {extra[0]}: a file that was not part of the store when it was "
                                f"written ({len(extra)} such); {_ADVICE}")  # fmt: skip


# One writer per store -------------------------------------------------------------------------
_WRITING: set[str] = set()  # stores this process is writing (flock does not see one process twice everywhere)


def _lock_path(target: Path) -> Path:
    return target.with_name(f".{target.name}.lock")


@contextlib.contextmanager
def writer_lock(target: str | os.PathLike):
    """Hold the exclusive write lock of store ``target`` (an OS lock on ``.NAME.lock``
    beside it, released when the holder exits, even by SIGKILL), or raise
    :class:`ConcurrentWriteError` at once if another writer holds it."""
    target = Path(target)
    key = str(target.resolve())
    if key in _WRITING:
        raise ConcurrentWriteError(f"{target}: already being written by this process")
    lock = _lock_path(target)
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ConcurrentWriteError(f"{target}: another process is writing it (it holds {lock}); "
                                       "two runs of one experiment at once?") from None  # fmt: skip
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            same = False  # its holder removed it between our open and flock: take it again
        if same:
            break
        os.close(fd)
    _WRITING.add(key)
    try:
        yield
    finally:
        _WRITING.discard(key)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(lock)  # while still holding it, so no one else can hold this inode
        os.close(fd)


def _leftovers(target: Path) -> list[Path]:
    return sorted(target.parent.glob(f".{target.name}.tmp-*")) + sorted(target.parent.glob(f".{target.name}.old-*"))


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def sweep_leftovers(root: str | os.PathLike) -> list[Path]:
    """Remove the temporary and replaced stores (``.NAME.tmp-*``, ``.NAME.old-*``) that
    killed writers left under ``root``: only those of stores whose write lock is free
    (a live writer holds its lock, so its leftovers are kept). Returns what was removed."""
    root = Path(root)
    removed = []
    if not root.exists():
        return removed
    targets = set()
    for p in root.rglob(".*.tmp-*"):
        targets.add(p.with_name(p.name[1:].rsplit(".tmp-", 1)[0]))
    for p in root.rglob(".*.old-*"):
        targets.add(p.with_name(p.name[1:].rsplit(".old-", 1)[0]))
    for target in sorted(targets):
        try:
            with writer_lock(target):
                for p in _leftovers(target):
                    _remove(p)
                    removed.append(p)
        except ConcurrentWriteError:
            continue
    return removed


# Atomic replacement ---------------------------------------------------------------------------
_RENAME_EXCHANGE = 2
try:
    _renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
except (AttributeError, OSError):  # not glibc >= 2.28
    _renameat2 = None


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directories in one atomic step (Linux renameat2), if this filesystem can."""
    if _renameat2 is None:
        return False
    at_fdcwd = -100
    if _renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _into_place(tmp: Path, target: Path) -> None:
    """Move the finished store ``tmp`` to ``target``. An existing target is swapped out
    atomically where the filesystem allows (then ``tmp`` holds the old store, removed
    after); elsewhere it is moved aside to ``.NAME.old-*`` first, and a kill between the
    two renames leaves no target (the job reruns; the next write removes the rest)."""
    if not target.exists():
        os.replace(tmp, target)
    elif _exchange(tmp, target):
        shutil.rmtree(tmp)
    else:
        old = target.with_name(f".{target.name}.old-{uuid.uuid4().hex[:8]}")
        os.replace(target, old)
        os.replace(tmp, target)
        shutil.rmtree(old)


async def _other_tasks_done(seconds: float) -> None:
    me = asyncio.current_task()
    deadline = asyncio.get_running_loop().time() + seconds
    while pending := [t for t in asyncio.all_tasks() if t is not me]:
        left = deadline - asyncio.get_running_loop().time()
        if left <= 0:
            return
        await asyncio.wait(pending, timeout=left)


def _settle_writes(seconds: float = 30.0) -> None:
    """Wait for zarr's writes still in flight. When one chunk's write fails, zarr raises
    at once while its sibling writes run on in zarr's IO loop, and each recreates its
    directories (the parent ``mkdir``) before writing: removing a failed store before
    they end can leave it behind (seen under ENOSPC, about 1 write in 15)."""
    zarr.core.sync.sync(_other_tasks_done(seconds))


def _named(exc: OSError, target: Path) -> OSError:
    """The same error, naming the store (and the file, where the OS said which)."""
    where = f" ({exc.filename})" if exc.filename else ""
    return OSError(exc.errno, f"{exc.strerror or exc}: writing {target}{where}")


@contextlib.contextmanager
def atomic_group(target: str | os.PathLike, kind: str, attrs: dict | None = None,
                 fingerprint: dict | None = None):  # fmt: skip
    """Yield a zarr group in a temporary directory; on success record the manifest of its
    files, mark it complete and move it to ``target`` (replacing an existing one). One
    writer at a time (:func:`writer_lock`); on error nothing is left."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    with writer_lock(target):
        for stale in _leftovers(target):  # left by a killed writer: we hold the lock, so it is dead
            _remove(stale)
        tmp = target.with_name(f".{target.name}.tmp-{uuid.uuid4().hex[:8]}")
        try:
            group = zarr.open_group(tmp, mode="w", zarr_format=3)
            head = {"depi_layout": LAYOUT_VERSION, "kind": kind, "complete": False, **(attrs or {})}
            if fingerprint is not None:
                head["fingerprint"] = fingerprint
            group.attrs.update(provenance.canonical(head))
            yield group
            final = {**group.attrs.asdict(), "complete": True}
            final["manifest"] = manifest(tmp)
            final["attrs_sha256"] = _attrs_digest(final)
            group.attrs.update(final)
            _into_place(tmp, target)
        except OSError as exc:
            raise _named(exc, target) from exc
        finally:
            if tmp.exists():
                _settle_writes()
                shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike):
    """Yield a temporary path beside ``path``; on success it is renamed into place (one
    writer at a time, :func:`writer_lock`); on error nothing is left. Errors name ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with writer_lock(path):
        for stale in _leftovers(path):
            _remove(stale)
        tmp = path.with_name(f".{path.name}.tmp-{uuid.uuid4().hex[:8]}")
        try:
            yield tmp
            os.replace(tmp, path)
        except OSError as exc:
            raise _named(exc, path) from exc
        finally:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write a text output atomically (a temporary file renamed into place); errors name it."""
    with atomic_file(path) as tmp, open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())


def write_json(path, obj) -> None:
    write_text(path, json.dumps(provenance.canonical(obj), indent=2) + "\n")


# Reading ------------------------------------------------------------------------------------
def _open(path: Path) -> zarr.Group:
    if not path.exists():
        raise IncompleteStoreError(f"{path}: no such store")
    try:
        return zarr.open_group(path, mode="r")
    except Exception as exc:  # zarr raises several types for a broken store
        raise DamagedStoreError(f"{path}: not a readable zarr group ({type(exc).__name__}: {exc}); {_ADVICE}") from exc


def open_complete(path: str | os.PathLike, kind: str, expect: dict | None = None) -> zarr.Group:
    """Open a finished store of ``kind`` for reading, verified against its manifest;
    with ``expect``, also check the fingerprint it was written under. Refuse anything else."""
    path = Path(path)
    group = _open(path)
    attrs = group.attrs.asdict()
    if attrs.get("depi_layout") != LAYOUT_VERSION:
        old = attrs.get("depi_layout")
        changed = "; ".join(f"{v}: {LAYOUT_CHANGES[v]}" for v in sorted(LAYOUT_CHANGES)
                            if not isinstance(old, int) or v > old)  # fmt: skip
        raise IncompleteStoreError(f"{path}: layout version {old!r}, expected {LAYOUT_VERSION} (written by another "
                                   f"depi version; since then {changed}); delete it (or the experiment's results) "
                                   "or use a new experiment name")  # fmt: skip
    if attrs.get("kind") != kind:
        raise IncompleteStoreError(f"{path}: a {attrs.get('kind')!r} store, expected {kind!r}")
    if attrs.get("complete") is not True:
        raise IncompleteStoreError(f"{path}: not marked complete (a writer was interrupted)")
    verify(path, attrs)
    if expect is not None:
        provenance.check(path, attrs.get("fingerprint"), expect)
    return group


def read(group: zarr.Group, name: str, where) -> np.ndarray:
    """``group[name]`` as an array; any zarr or codec error becomes a
    :class:`DamagedStoreError` naming the store and the array."""
    try:
        return group[name][...]
    except Exception as exc:
        raise DamagedStoreError(f"{where}: array {name!r}: {type(exc).__name__}: {exc}; {_ADVICE}") from exc


def fingerprint_of(path: str | os.PathLike, kind: str) -> dict | None:
    """The fingerprint a complete, verified store was written under."""
    return open_complete(path, kind).attrs.get("fingerprint")


def write_array(group: zarr.Group, name: str, data, dims: tuple[str, ...]) -> None:
    data = np.asarray(data)
    if data.ndim != len(dims):
        raise ValueError(f"{name}: {data.ndim}-d array for dimensions {dims}")
    group.create_array(name, data=data, dimension_names=dims, overwrite=True)


# Twin data and observations --------------------------------------------------------------
def save_twin(path, twin: TwinData, model_name: str, param_names, started: float | None = None,
              fingerprint: dict | None = None, input_names=(), source: str = "twin") -> None:  # fmt: skip
    """The experiment's data (see Kinds). ``started``: the experiment's start (Unix time),
    for its wall time. Records ``data_digest``, the digest of what the posterior depends
    on in the data (:func:`data_digest`)."""
    has_truth = twin.truth is not None
    attrs = {"dt": twin.obs.dt, "t0": twin.obs.t0, "steps": twin.steps, "has_truth": has_truth,
             "model": model_name, "param_names": list(param_names), "input_names": list(input_names),
             "source": str(source), "started": started, "data_digest": data_digest(twin.obs, twin.inputs)}  # fmt: skip
    with atomic_group(path, "twin", attrs, fingerprint) as g:
        if has_truth:
            write_array(g, "truth", twin.truth, ("time_all", "component"))
            write_array(g, "true_params", twin.params, ("parameter",))
        write_array(g, "y", twin.obs.y, ("time", "component"))
        write_array(g, "mask", twin.obs.mask, ("time", "component"))
        if twin.inputs.shape[1]:
            write_array(g, "inputs", twin.inputs, ("time_all", "input"))


def data_digest(obs: Observations, inputs: np.ndarray | None = None) -> str:
    """What the sampled posterior depends on in the data: values, mask and time grid, and
    the known inputs over the window (if the model has any)."""
    if inputs is None or inputs.shape[1] == 0:
        return provenance.array_digest(obs.y, obs.mask, dt=float(obs.dt), t0=float(obs.t0))
    return provenance.array_digest(obs.y, obs.mask, inputs[: obs.m + 1], dt=float(obs.dt), t0=float(obs.t0))


def load_twin(path, expect: dict | None = None) -> TwinData:
    g = open_complete(path, "twin", expect)
    attrs = g.attrs
    obs = Observations(y=read(g, "y", path), mask=read(g, "mask", path), dt=attrs["dt"], t0=attrs["t0"])
    steps = int(attrs["steps"])
    inputs = read(g, "inputs", path) if attrs["input_names"] else np.zeros((steps + 1, 0))
    if attrs["has_truth"]:
        return TwinData(truth=read(g, "truth", path), params=read(g, "true_params", path), obs=obs, inputs=inputs)
    return TwinData(truth=None, params=None, obs=obs, inputs=inputs)


def load_twin_attrs(path, expect: dict | None = None) -> dict:
    return open_complete(path, "twin", expect).attrs.asdict()


def save_observations(path, obs: Observations) -> None:
    with atomic_group(path, "observations", {"dt": obs.dt, "t0": obs.t0, "data_digest": data_digest(obs)}) as g:
        write_array(g, "y", obs.y, ("time", "component"))
        write_array(g, "mask", obs.mask, ("time", "component"))


def load_observations(path) -> Observations:
    """Observations from an ``observations`` or a ``twin`` store."""
    kind = _open(Path(path)).attrs.get("kind")
    if kind == "twin":
        return load_twin(path).obs
    g = open_complete(path, "observations")
    return Observations(y=read(g, "y", path), mask=read(g, "mask", path), dt=g.attrs["dt"], t0=g.attrs["t0"])


# Chain checkpoints ----------------------------------------------------------------------
def save_checkpoint(path, state: ChainState, trace: Trace, settings: SamplerSettings, info: dict | None = None,
                    fingerprint: dict | None = None, seeding: Seeding | None = None):  # fmt: skip
    """Write the chain state after a run of sweeps, with that run's trace (and the
    seeding relaxations step by step, if given)."""
    attrs = {
        "sweep": int(state.sweep),
        "beta": settings.beta(state.sweep - 1) if state.sweep > 0 else float(settings.beta0),
        "rng_state": state.rng_state,
        "moments_count": int(state.moments.count),
        "settings": dataclasses.asdict(settings),
        "kernels": list(state.kernels),
        "info": info or {},
    }
    if seeding is not None:
        attrs["seeding_winner"] = int(seeding.winner)
        attrs["seeding_splice"] = int(seeding.splice)
    with atomic_group(path, "checkpoint", attrs, fingerprint) as g:
        for name, dims in _STATE_ARRAYS.items():
            write_array(g, name, getattr(state, name), dims)
        for kname, kstate in state.kernels.items():
            kg = g.require_group("kernel").create_group(kname)
            for name, dims in KERNELS[kname].DIMS.items():
                write_array(kg, name, getattr(kstate, name), dims)
        for name in _MOMENT_ARRAYS:
            write_array(g, f"moments_{name}", getattr(state.moments, name), ("site",))
        tg = g.create_group("trace")
        for name, dims in _TRACE_DIMS.items():
            write_array(tg, name, getattr(trace, name), dims)
        if seeding is not None:
            sg = g.create_group("seeding")
            for name, dims in _SEEDING_DIMS.items():
                write_array(sg, name, getattr(seeding, name), dims)


def load_checkpoint_attrs(path, expect: dict | None = None) -> dict:
    """The attributes of a complete, verified checkpoint, without reading its arrays."""
    return open_complete(path, "checkpoint", expect).attrs.asdict()


def load_checkpoint_info(path, expect: dict | None = None) -> dict:
    """The ``info`` attribute of a complete checkpoint, without reading its arrays."""
    return load_checkpoint_attrs(path, expect)["info"]


def peek_checkpoint_info(path) -> dict | None:
    """The ``info`` attribute of a checkpoint (its step, sweeps and seconds) read straight
    from its ``zarr.json``, unverified: for runtime estimates only, never for results.
    None if there is no such checkpoint or it cannot be read."""
    try:
        info = json.loads((store_of(path) / "zarr.json").read_text())["attributes"]["info"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return info if isinstance(info, dict) else None


def load_checkpoint(path, expect: dict | None = None) -> tuple[ChainState, Trace, dict]:
    """(state, trace, attributes) of a complete checkpoint."""
    g = open_complete(path, "checkpoint", expect)
    attrs = g.attrs.asdict()
    missing = [name for name in _STATE_ARRAYS if name not in g]
    if missing:
        raise DamagedStoreError(f"{path}: no {missing[0]!r} array; {_ADVICE}")
    moments = Moments(int(attrs["moments_count"]), *(read(g, f"moments_{n}", path) for n in _MOMENT_ARRAYS))
    kernels = {}
    for kname in attrs["kernels"]:
        if kname not in KERNELS:
            raise DamagedStoreError(f"{path}: state of an unknown kernel {kname!r} (known: {list(KERNELS)})")
        kind = KERNELS[kname]
        where = f"{path}/kernel/{kname}"
        if f"kernel/{kname}" not in g:
            raise DamagedStoreError(f"{where}: missing; {_ADVICE}")
        kg = g[f"kernel/{kname}"]
        kernels[kname] = kind.State(**{name: read(kg, name, where) for name in kind.DIMS})
    state = ChainState(
        **{name: read(g, name, path) for name in _STATE_ARRAYS},
        sweep=int(attrs["sweep"]),
        rng_state=attrs["rng_state"],
        moments=moments,
        kernels=kernels,
    )
    tg = g["trace"]
    trace = Trace(**{name: read(tg, name, f"{path}/trace") for name in _TRACE_DIMS})
    return state, trace, attrs


def load_chain(paths, expect: dict | None = None) -> tuple[ChainState, Trace, list[dict]]:
    """One chain's checkpoints, in sweep order: (the last one's state, their traces
    concatenated, each one's ``info`` attribute)."""
    if not paths:
        raise ValueError("paths: a chain needs at least one checkpoint, got none")
    traces, infos = [], []
    for p in paths:
        state, trace, attrs = load_checkpoint(p, expect=expect)
        traces.append(trace)
        infos.append(attrs["info"])
    return state, Trace.concat(traces), infos


def load_seeding(path, expect: dict | None = None) -> Seeding | None:
    """The seeding relaxations kept in a (burn-in) checkpoint, or None if it has none."""
    g = open_complete(path, "checkpoint", expect)
    if "seeding_winner" not in g.attrs:
        return None
    if "seeding" not in g:
        raise DamagedStoreError(f"{path}: no 'seeding' group; {_ADVICE}")
    where = f"{path}/seeding"
    return Seeding(**{name: read(g["seeding"], name, where) for name in _SEEDING_DIMS},
                   winner=int(g.attrs["seeding_winner"]), splice=int(g.attrs.get("seeding_splice", -1)))  # fmt: skip


# Merged accumulators and forecasts -------------------------------------------------------------
def save_accumulators(path, mom: Moments, m1: int, D: int, param_names, fingerprint: dict | None = None,
                      chains: list[str] | None = None) -> None:  # fmt: skip
    """``posterior.zarr``: merged accumulators over sites (time x component, then
    parameters); ``chains``: the checkpoints merged."""
    attrs = {"count": int(mom.count), "m1": int(m1), "D": int(D), "param_names": list(param_names),
             "chains": list(chains or [])}  # fmt: skip
    with atomic_group(path, "accumulators", attrs, fingerprint) as g:
        for name in _MOMENT_ARRAYS:
            write_array(g, name, getattr(mom, name), ("site",))


def load_accumulators(path, expect: dict | None = None) -> Moments:
    g = open_complete(path, "accumulators", expect)
    return Moments(int(g.attrs["count"]), *(read(g, n, path) for n in _MOMENT_ARRAYS))


def save_forecast(path, fc, t, fingerprint: dict | None = None) -> None:
    """``forecast.zarr``: ensemble ``mean``, ``rms``, ``skewness``, ``kurtosis`` and
    ``from_mean`` as (time_pred, component) from t_m on, and ``time_pred``."""
    with atomic_group(path, "forecast", {"members": int(fc.ensemble.shape[0])}, fingerprint) as g:
        for name in ("mean", "rms", "skewness", "kurtosis"):
            write_array(g, name, fc.field(name), ("time_pred", "component"))
        write_array(g, "from_mean", fc.from_mean, ("time_pred", "component"))
        write_array(g, "time_pred", t[: fc.from_mean.shape[0]], ("time_pred",))


def load_forecast(path, expect: dict | None = None) -> dict:
    g = open_complete(path, "forecast", expect)
    return {n: read(g, n, path) for n in ("mean", "rms", "skewness", "kurtosis", "from_mean", "time_pred")}


# Reduced results ---------------------------------------------------------------------------
MOMENT_FIELDS = ("mean", "rms", "skewness", "kurtosis")


def save_moments(path, fields: dict, t: np.ndarray, m1: int, from_mean: np.ndarray | None, params: dict,
                 observed_until: int | None = None, fingerprint: dict | None = None,
                 config: dict | None = None) -> None:  # fmt: skip
    """``moments.zarr``: ``mean``, ``rms``, ``skewness``, ``kurtosis`` of shape (time,
    component) over the sampled window (path-integral moments, n < ``m1``) and the
    prediction window (RK4 ensemble); ``time``; ``forecast_from_mean (time_pred,
    component)``; attrs ``assimilation_steps`` (= m + 1), ``observed_until`` (the last n
    with data), ``params`` (name -> [mean, sd]), ``fingerprint`` and ``config`` (the
    full effective configuration)."""
    attrs = {"assimilation_steps": int(m1), "params": {k: [float(a), float(b)] for k, (a, b) in params.items()},
             "observed_until": int(m1 - 1 if observed_until is None else observed_until),
             "config": config or {}}  # fmt: skip
    with atomic_group(path, "moments", attrs, fingerprint) as g:
        for name in MOMENT_FIELDS:
            write_array(g, name, fields[name], ("time", "component"))
        write_array(g, "time", t[: fields["mean"].shape[0]], ("time",))
        if from_mean is not None:
            write_array(g, "forecast_from_mean", from_mean, ("time_pred", "component"))


def load_moments(path, expect: dict | None = None) -> dict:
    g = open_complete(path, "moments", expect)
    out = {name: read(g, name, path) for name in (*MOMENT_FIELDS, "time")}
    if "forecast_from_mean" in g:
        out["forecast_from_mean"] = read(g, "forecast_from_mean", path)
    out.update(g.attrs.asdict())
    return out


# The draws as ArviZ InferenceData -----------------------------------------------------------
def save_draws(path, idata) -> None:
    """``draws.nc``: an ``arviz.InferenceData`` as one netCDF4 file (h5netcdf, zlib),
    written atomically (read back whole before it is moved into place)."""
    import arviz as az

    with atomic_file(path) as tmp:
        idata.to_netcdf(str(tmp), engine="h5netcdf")
        with az.rc_context({"data.load": "eager"}):
            az.from_netcdf(str(tmp), engine="h5netcdf")


def load_draws(path, expect: dict | None = None):
    """``draws.nc`` as ``arviz.InferenceData`` (loaded into memory, the file closed);
    with ``expect``, refused unless written under that fingerprint (its posterior's
    ``fingerprint`` attribute, JSON)."""
    import arviz as az

    path = Path(path)
    if not path.is_file():
        raise IncompleteStoreError(f"{path}: no such file")
    try:
        with az.rc_context({"data.load": "eager"}):  # in memory, the file closed
            idata = az.from_netcdf(str(path), engine="h5netcdf")
        stored = json.loads(idata.posterior.attrs["fingerprint"])
    except Exception as exc:  # h5py, xarray and json raise several types for a broken file
        raise DamagedStoreError(f"{path}: not a readable InferenceData file of depi ({type(exc).__name__}: {exc}); "
                                f"{_ADVICE}") from exc  # fmt: skip
    if expect is not None:
        provenance.check(path, stored, expect)
    return idata
