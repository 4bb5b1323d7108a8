"""Observation files: the measured data (and known inputs) a user gives instead of a twin.

:func:`read_observations` reads one file, chosen by its suffix, and checks it against the
model's component names and input names; :func:`write_csv`, :func:`write_netcdf` and
:func:`write_zarr` write the same content. Every problem is a ``ValueError`` that names
the file, the column (or variable), the line or time index, and the bad value.

Formats
-------
``.csv``
    A header row, then one row per time. Columns, in any order:

    - ``time``: the times t_n (required);
    - one column per observed state component, named by the model's component names
      (``x0``, ``x1``, ... unless the model names them, e.g. ``V``, ``m``, ``h``, ``n``).
      A component without a column is not observed at all. An empty cell, ``nan`` or
      ``NaN`` means "not observed at that time"; ``inf`` is an error;
    - one column per known input of the model, named by its input name (required, and
      a finite number in every row: inputs are known at every time).

    Any other column name is refused (a column ``x7`` for a model with D = 4 components
    is refused this way). Cells are plain decimal numbers (what Python's ``float``
    reads); surrounding spaces are ignored, blank lines are skipped, and every other
    row must have as many cells as the header. :func:`write_csv` writes each number as
    ``repr(float(v))``, the shortest text that reads back to the same float, so a file
    it writes reads back bit for bit.
``.nc`` (netCDF, read by xarray's ``h5netcdf`` engine, else its ``scipy`` one) and ``.zarr`` (a directory)
    An xarray Dataset with

    - a coordinate ``time`` along dimension ``time`` (plain numbers: CF time units are
      not decoded);
    - a data variable ``observations`` with dimensions (``time``, ``component``),
      NaN (or the variable's ``_FillValue``) where not observed, ``inf`` an error. The
      ``component`` coordinate holds either component names (strings) or integer
      component indices 0..D-1; components not listed are not observed;
    - one data variable per known input, named by its input name, dimension ``time``,
      finite everywhere.

    Other data variables are refused (so a misspelt input name is caught).

The time grid
-------------
At least 2 times, strictly increasing and uniform: with dt = (t[N-1] - t[0]) / (N - 1),
every time must satisfy |t_n - (t_0 + n dt)| <= 1e-9 * max(1, |t_n|) (so rounding in a
grid written as ``0.02 * n`` is accepted). The grid step reported is the shortest decimal
(at most 12 significant digits) within 1e-12 of that dt, relative, that satisfies the same
bound (0.02, not 0.020000000000000004), else that dt; t_0 = t[0]; the times are returned
as read.
"""

from __future__ import annotations

import csv
import math
import os
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SUFFIXES = (".csv", ".nc", ".zarr")
TIME = "time"
OBSERVATIONS = "observations"
COMPONENT = "component"
GRID_RTOL = 1e-9  # |t_n - (t0 + n dt)| <= GRID_RTOL * max(1, |t_n|)


@dataclass(frozen=True, eq=False)
class DataFile:
    """The content of an observation file (arrays read-only).

    Attributes
    ----------
    path : str
        The file it was read from.
    t : (N,) float64
        The times, as read (uniform within the tolerance in the module docstring).
    y : (N, D) float64
        Observations, NaN where not observed.
    mask : (N, D) bool
        True where observed (a finite value is given).
    inputs : (N, U) float64
        The known inputs, in the model's input order (shape (N, 0) without inputs).
    dt : float
        The grid step, (t[N-1] - t[0]) / (N - 1).
    t0 : float
        t[0].
    """

    path: str
    t: np.ndarray
    y: np.ndarray
    mask: np.ndarray
    inputs: np.ndarray
    dt: float
    t0: float


@dataclass(frozen=True)
class _Columns:
    """What a reader found, before the checks common to every format.

    ``obs`` maps component index -> (N,) values; ``field(key)`` describes a column or
    variable in a message (key: ``"time"``, a component index, or an input name);
    ``row(n)`` describes row n; ``text(key, n)`` shows the value as the file has it.
    """

    t: np.ndarray
    obs: dict[int, np.ndarray]
    inputs: dict[str, np.ndarray]
    field: Callable[[object], str]
    row: Callable[[int], str]
    text: Callable[[object, int], str]
    listing: str  # what the file holds, for "missing" messages: "header: time, V"


def read_observations(path, *, component_names: Sequence[str], input_names: Sequence[str] = ()) -> DataFile:
    """Read and check an observation file (format by suffix: see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        A ``.csv`` or ``.nc`` file, or a ``.zarr`` directory.
    component_names : sequence of str
        The model's D component names (``x0``, ``x1``, ... by default).
    input_names : sequence of str
        The model's known inputs; each must be given at every time.

    Returns
    -------
    DataFile

    Raises
    ------
    ValueError
        Naming the file, the column or variable, the row and the value, for a missing
        file, an unsupported suffix, and every violation of the format.
    """
    name = os.fspath(path)
    components, inputs = _check_names(component_names, input_names)
    suffix = Path(name).suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(
            f"{name}: unsupported file type {Path(name).suffix!r} (supported: {', '.join(SUFFIXES)})"
        )
    if not os.path.exists(name):
        raise ValueError(f"{name}: no such file or directory")
    if suffix == ".csv":
        cols = _read_csv(name, components, inputs)
    else:
        cols = _read_dataset(name, suffix, components, inputs)
    return _check(name, cols, components, inputs)


def write_csv(
    path, t, y, mask, inputs, *, component_names: Sequence[str], input_names: Sequence[str] = ()
) -> None:
    """Write an observation CSV that :func:`read_observations` reads back bit for bit.

    Columns: ``time``, the components observed at least once (in model order), then
    the inputs. Numbers are written as ``repr(float(v))``; entries where ``mask`` is
    False are empty cells (read back as NaN, whatever ``y`` holds there).

    Parameters
    ----------
    path : str or os.PathLike
    t : (N,) float
    y : (N, D) float
        Finite where ``mask`` is True.
    mask : (N, D) bool
    inputs : (N, U) float
        Finite everywhere.
    component_names : sequence of str, length D
    input_names : sequence of str, length U
    """
    name = os.fspath(path)
    t, y, mask, u, components, inputs = _check_arrays(name, t, y, mask, inputs, component_names, input_names)
    observed = [a for a in range(len(components)) if mask[:, a].any()]
    header = [TIME] + [components[a] for a in observed] + list(inputs)

    def write(tmp):
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            out = csv.writer(f, lineterminator="\n")
            out.writerow(header)
            for n in range(t.shape[0]):
                obs = [repr(float(y[n, a])) if mask[n, a] else "" for a in observed]
                out.writerow([repr(float(t[n]))] + obs + [repr(float(v)) for v in u[n]])

    _replace_file(name, write)


def write_netcdf(
    path, t, y, mask, inputs, *, component_names: Sequence[str], input_names: Sequence[str] = ()
) -> None:
    """Write an observation netCDF-4 file (h5netcdf engine) in the layout of the module
    docstring: every component in ``observations`` (NaN where ``mask`` is False),
    ``component`` holding the names. Arguments as for :func:`write_csv`."""
    name = os.fspath(path)
    ds = _dataset(*_check_arrays(name, t, y, mask, inputs, component_names, input_names))
    _replace_file(name, lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf"))


def write_zarr(
    path, t, y, mask, inputs, *, component_names: Sequence[str], input_names: Sequence[str] = ()
) -> None:
    """Write an observation zarr store (format 3, not consolidated) in the layout of the
    module docstring, like :func:`write_netcdf`. An existing store at ``path`` is
    replaced; any other existing file or directory there is refused."""
    name = os.fspath(path)
    ds = _dataset(*_check_arrays(name, t, y, mask, inputs, component_names, input_names))
    if os.path.exists(name) and not any(
        os.path.exists(os.path.join(name, k)) for k in ("zarr.json", ".zgroup")
    ):
        raise ValueError(f"{name}: exists and is not a zarr store; not overwriting it")
    ds.to_zarr(name, mode="w", consolidated=False)


# --- reading -------------------------------------------------------------------------


def _check_names(component_names, input_names) -> tuple[tuple[str, ...], tuple[str, ...]]:
    components, inputs = tuple(component_names), tuple(input_names)
    for what, names in (("component_names", components), ("input_names", inputs)):
        for v in names:
            if not isinstance(v, str) or not v.strip() or v != v.strip():
                raise ValueError(
                    f"{what}: names must be non-empty strings without surrounding spaces, got {v!r}"
                )
        if len(set(names)) != len(names):
            raise ValueError(f"{what}: names must be unique, got {names}")
        if TIME in names:
            raise ValueError(f"{what}: {TIME!r} is reserved for the time column")
    if not components:
        raise ValueError("component_names: the model has no components")
    if both := sorted(set(components) & set(inputs)):
        raise ValueError(f"input_names: {both[0]!r} is also a component name")
    return components, inputs


def _names_text(names: Sequence[str]) -> str:
    """Names for a message: ``x0..x19`` for default names, ``V, m, h, n`` otherwise."""
    names = tuple(names)
    if not names:
        return "none"
    if len(names) > 3 and names == tuple(f"x{i}" for i in range(len(names))):
        return f"x0..x{len(names) - 1}"
    if len(names) > 12:
        return ", ".join(names[:5]) + f", ..., {names[-1]} ({len(names)} in all)"
    return ", ".join(names)


def _model_text(components, inputs) -> str:
    return f"components: {_names_text(components)}; inputs: {_names_text(inputs)}"


def _read_csv(name: str, components, inputs) -> _Columns:
    try:
        with open(name, newline="", encoding="utf-8-sig") as f:
            records = [(line, [c.strip() for c in row]) for line, row in _csv_rows(f)]
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise ValueError(f"{name}: cannot be read as CSV: {e}") from None
    if not records:
        raise ValueError(f"{name}: empty file (expected a header row with a {TIME!r} column)")
    (header_line, header), rows = records[0], records[1:]
    seen: dict[str, int] = {}
    for j, col in enumerate(header, start=1):
        if not col:
            raise ValueError(f"{name}: line {header_line}: header column {j} has no name")
        if col in seen:
            raise ValueError(
                f"{name}: column {col!r} appears twice in the header (columns {seen[col]} and {j})"
            )
        seen[col] = j
        if col != TIME and col not in components and col not in inputs:
            raise ValueError(
                f"{name}: column {col!r} is not a component or input of the model "
                f"({_model_text(components, inputs)})"
            )
    if TIME not in seen:
        raise ValueError(f"{name}: no {TIME!r} column (header: {', '.join(header)})")
    cells = {col: [] for col in header}
    values = {col: np.empty(len(rows)) for col in header}
    for n, (line, row) in enumerate(rows):
        if len(row) != len(header):
            raise ValueError(
                f"{name}: line {line}: {len(row)} cells, but the header has {len(header)} columns"
            )
        for col, cell in zip(header, row):
            try:
                values[col][n] = float(cell) if cell else math.nan
            except ValueError:
                raise ValueError(f"{name}: line {line}, column {col!r}: not a number: {cell!r}") from None
            cells[col].append(cell)
    lines = [line for line, _ in rows]
    key = {TIME: TIME, **{a: c for a, c in enumerate(components)}, **{c: c for c in inputs}}
    return _Columns(
        t=values[TIME],
        obs={a: values[c] for a, c in enumerate(components) if c in values},
        inputs={c: values[c] for c in inputs if c in values},
        field=lambda k: f"column {key[k]!r}",
        row=lambda n: f"line {lines[n]}",
        text=lambda k, n: repr(cells[key[k]][n]) if cells[key[k]][n] else "an empty cell",
        listing=f"header: {', '.join(header)}",
    )


def _csv_rows(f):
    """(1-based line number, cells) of the non-blank rows."""
    reader = csv.reader(f)
    for row in reader:
        if any(c.strip() for c in row):
            yield reader.line_num, row


def _open_dataset(name: str, suffix: str):
    import xarray as xr

    opts = {"decode_times": False, "decode_timedelta": False}
    if suffix == ".zarr":
        try:
            return xr.open_dataset(name, engine="zarr", consolidated=False, **opts).load()
        except Exception as e:  # every failure to open is the same user error
            raise ValueError(f"{name}: cannot be opened as a zarr store: {type(e).__name__}: {e}") from None
    errors = []
    for engine in ("h5netcdf", "scipy"):
        try:
            with xr.open_dataset(name, engine=engine, **opts) as ds:
                return ds.load()
        except Exception as e:
            errors.append(f"{engine}: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")
    raise ValueError(f"{name}: cannot be opened as netCDF ({'; '.join(errors)})")


def _read_dataset(name: str, suffix: str, components, inputs) -> _Columns:
    ds = _open_dataset(name, suffix)
    variables = f"variables: {', '.join(map(str, ds.variables)) or 'none'}"
    if TIME not in ds.variables:
        raise ValueError(f"{name}: no {TIME!r} coordinate ({variables})")
    time = ds[TIME]
    if time.dims != (TIME,) or time.dtype.kind not in "iuf":
        raise ValueError(
            f"{name}: coordinate {TIME!r} must be numbers along dimension {TIME!r}, "
            f"got dims {time.dims} of dtype {time.dtype}"
        )
    for v in ds.data_vars:
        if v != OBSERVATIONS and v not in inputs:
            raise ValueError(
                f"{name}: data variable {v!r} is neither {OBSERVATIONS!r} nor an input of the model "
                f"({_model_text(components, inputs)})"
            )
    obs, labels = {}, {}
    if OBSERVATIONS in ds.data_vars:
        obs, labels = _read_observations_variable(name, ds[OBSERVATIONS], components)
    u = {}
    for c in inputs:
        if c in ds.variables:
            if ds[c].dims != (TIME,) or ds[c].dtype.kind not in "iuf":
                raise ValueError(
                    f"{name}: variable {c!r} (a model input) must be numbers along dimension {TIME!r}, "
                    f"got dims {ds[c].dims} of dtype {ds[c].dtype}"
                )
            u[c] = np.asarray(ds[c].values, dtype=np.float64)
    t = np.asarray(time.values, dtype=np.float64)
    columns = {TIME: t, **obs, **u}

    def field(k):
        if k == TIME:
            return f"coordinate {TIME!r}"
        if k in labels:
            return f"variable {OBSERVATIONS!r}, {COMPONENT} {labels[k]!r}"
        return f"variable {k!r}"

    return _Columns(
        t=t, obs=obs, inputs=u, field=field,
        row=lambda n: f"time index {n}",
        text=lambda k, n: repr(float(columns[k][n])),
        listing=variables,
    )  # fmt: skip


def _read_observations_variable(name: str, var, components) -> tuple[dict, dict]:
    """Component index -> (N,) values, and component index -> its label in the file."""
    if set(var.dims) != {TIME, COMPONENT} or var.ndim != 2:
        raise ValueError(
            f"{name}: variable {OBSERVATIONS!r} must have dims ({TIME!r}, {COMPONENT!r}), got {var.dims}"
        )
    if var.dtype.kind not in "iuf":
        raise ValueError(f"{name}: variable {OBSERVATIONS!r} must hold numbers, got dtype {var.dtype}")
    if COMPONENT not in var.coords:
        raise ValueError(
            f"{name}: variable {OBSERVATIONS!r} has no {COMPONENT!r} coordinate "
            "(it must give the component names or indices)"
        )
    values = np.asarray(var.transpose(TIME, COMPONENT).values, dtype=np.float64)
    coord = var[COMPONENT].values
    D = len(components)
    obs, labels = {}, {}
    for j, label in enumerate(coord.tolist()):
        if isinstance(label, bytes):
            label = label.decode()
        if isinstance(label, str):
            if label not in components:
                raise ValueError(
                    f"{name}: {COMPONENT} coordinate: {label!r} is not a component of the model "
                    f"(components: {_names_text(components)})"
                )
            a = components.index(label)
        elif isinstance(label, int) and not isinstance(label, bool) and coord.dtype.kind in "iu":
            if not 0 <= label < D:
                raise ValueError(
                    f"{name}: {COMPONENT} coordinate: index {label} is outside 0..{D - 1} "
                    f"(the model has D = {D} components)"
                )
            a = label
        else:
            raise ValueError(
                f"{name}: {COMPONENT} coordinate must hold component names or integer indices, "
                f"got {label!r} (dtype {coord.dtype})"
            )
        if a in obs:
            raise ValueError(f"{name}: {COMPONENT} coordinate: {label!r} appears twice")
        obs[a], labels[a] = values[:, j], label
    return obs, labels


def _check(name: str, cols: _Columns, components, inputs) -> DataFile:
    """The checks every format shares; the DataFile."""
    t, N = cols.t, cols.t.shape[0]
    if N < 2:
        raise ValueError(f"{name}: {N} time row(s), need at least 2 (the grid step is the time between rows)")
    where = cols.field(TIME)
    if (bad := np.flatnonzero(~np.isfinite(t))).size:
        n = int(bad[0])
        raise ValueError(
            f"{name}: {cols.row(n)}, {where}: time must be a finite number, got {cols.text(TIME, n)}"
        )
    if (bad := np.flatnonzero(~(t[1:] > t[:-1]))).size:
        n = int(bad[0]) + 1
        raise ValueError(
            f"{name}: {cols.row(n)}, {where}: times must be strictly increasing, "
            f"got {float(t[n])!r} after {float(t[n - 1])!r}"
        )
    t0, dt = float(t[0]), float((t[-1] - t[0]) / (N - 1))
    grid = t0 + np.arange(N) * dt
    if (bad := np.flatnonzero(np.abs(t - grid) > GRID_RTOL * np.maximum(1.0, np.abs(t)))).size:
        n = int(bad[0])
    else:
        dt = _round_step(t, t0, dt)
    if bad.size:
        raise ValueError(
            f"{name}: {cols.row(n)}, {where}: time {float(t[n])!r} is off the uniform grid t0 + n*dt: "
            f"expected {float(grid[n])!r} (n = {n}, t0 = {t0!r}, dt = {dt!r} from the first and last times), "
            f"found a step of {float(t[n] - t[n - 1])!r} from the previous time"
        )
    u = np.empty((N, len(inputs)))
    for k, c in enumerate(inputs):
        if c not in cols.inputs:
            raise ValueError(
                f"{name}: no {cols.field(c)}: the model has input {c!r}, which must be given at every time "
                f"({cols.listing})"
            )
        u[:, k] = cols.inputs[c]
        if (bad := np.flatnonzero(~np.isfinite(u[:, k]))).size:
            n = int(bad[0])
            raise ValueError(
                f"{name}: {cols.row(n)} (time {float(t[n])!r}), {cols.field(c)}: an input must be a finite "
                f"number at every time, got {cols.text(c, n)}"
            )
    y = np.full((N, len(components)), np.nan)
    for a, v in sorted(cols.obs.items()):
        bad = np.flatnonzero(np.isinf(v))
        if bad.size:
            n = int(bad[0])
            raise ValueError(
                f"{name}: {cols.row(n)} (time {float(t[n])!r}), {cols.field(a)}: "
                f"observation {cols.text(a, n)} is not finite (leave it empty or NaN where not observed)"
            )
        y[:, a] = v
    mask = ~np.isnan(y)
    if not mask.any():
        given = _names_text([components[a] for a in sorted(cols.obs)])
        raise ValueError(
            f"{name}: no observations: every component value is empty or NaN "
            f"(components in the file: {given}; {_model_text(components, inputs)})"
        )
    for a in (t, y, mask, u):
        a.flags.writeable = False
    return DataFile(path=name, t=t, y=y, mask=mask, inputs=u, dt=dt, t0=t0)


# --- writing -------------------------------------------------------------------------


def _round_step(t: np.ndarray, t0: float, dt: float) -> float:
    """The shortest decimal step (at most 12 significant digits) within 1e-12 of ``dt``
    (relative) whose grid fits ``t``, else ``dt``: a grid written from ``0.05 * n`` gives
    exactly 0.05 back, so sampling a file written from a twin is bit-identical to the twin."""
    tol = GRID_RTOL * np.maximum(1.0, np.abs(t))
    for digits in range(1, 13):
        candidate = float(f"{dt:.{digits}g}")
        close = abs(candidate - dt) <= 1e-12 * dt  # a rounding of the estimate, not another step
        if close and np.all(np.abs(t - (t0 + np.arange(t.size) * candidate)) <= tol):
            return candidate
    return dt


def _check_arrays(name, t, y, mask, inputs, component_names, input_names):
    components, input_names = _check_names(component_names, input_names)
    t = np.asarray(t, dtype=np.float64)
    y = np.array(y, dtype=np.float64)
    mask = np.asarray(mask)
    u = np.asarray(inputs, dtype=np.float64)
    N, D, U = t.shape[0] if t.ndim == 1 else -1, len(components), len(input_names)
    if t.ndim != 1:
        raise ValueError(f"{name}: t must have shape (N,), got {t.shape}")
    if y.shape != (N, D):
        raise ValueError(f"{name}: y must have shape (N, D) = ({N}, {D}), got {y.shape}")
    if mask.shape != (N, D) or mask.dtype != bool:
        raise ValueError(
            f"{name}: mask must be a bool array of shape ({N}, {D}), got {mask.dtype} {mask.shape}"
        )
    if u.shape != (N, U):
        raise ValueError(f"{name}: inputs must have shape (N, U) = ({N}, {U}), got {u.shape}")
    for what, values, ok in (("t", t, True), ("y", y, mask), ("inputs", u, True)):
        bad = np.argwhere(~np.isfinite(values) & ok)
        if bad.size:
            i = tuple(int(k) for k in bad[0])
            raise ValueError(f"{name}: {what}[{', '.join(map(str, i))}] = {float(values[i])!r} is not finite")
    y[~mask] = np.nan
    return t, y, mask, u, components, input_names


def _dataset(t, y, mask, u, components, inputs):
    import xarray as xr

    data = {OBSERVATIONS: ((TIME, COMPONENT), y)}
    data.update({c: ((TIME,), u[:, k]) for k, c in enumerate(inputs)})
    # object strings: zarr 3 stores them as variable-length strings (fixed-width numpy
    # strings have no zarr 3 specification and warn)
    coords = {TIME: t, COMPONENT: np.array(components, dtype=object)}
    return xr.Dataset(data, coords=coords)


def _replace_file(name: str, write) -> None:
    """Run ``write(tmp)`` into a temporary file beside ``name``, then move it into place."""
    folder, base = os.path.split(os.path.abspath(name))
    tmp = os.path.join(folder, f".{base}.{uuid.uuid4().hex}.tmp")
    try:
        write(tmp)
        os.replace(tmp, name)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
