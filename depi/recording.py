"""Rerun recordings (.rrd) of a chain's evolving paths: all rerun logging lives here.

One recording per chain (application id ``depi``, recording id
``<experiment>-chain<CC>``), written from the traces the chain's checkpoints hold (the
burn-in, then every sampling chunk), so it can always be rebuilt from them. Timeline
``sweep``: the chain's global sweep index, continuing across chunks.

Entities (component ``a`` as two digits)::

    paths/xAA      the current path x_a(t) over the window, a line strip (every K sweeps)
    mean/xAA       the running conditional mean (during recording, refreshed periodically)
    band/xAA       mean - RMS and mean + RMS, two line strips
    truth/xAA      the twin truth (static)
    obs/xAA        the observations (static points)
    scalars/action, scalars/action_measurement, scalars/action_model
                   A0 at beta = 1 and its two terms
    scalars/beta   the annealing factor
    scalars/accept/{overall,observed,unobserved,parameters}
                   acceptance since the previous trace point
    scalars/params/<name>

Path panels have model time on the horizontal axis, in time steps: n = (t - t0) / dt
(rerun's 2D views keep a 1:1 aspect ratio, and steps make the panels readable). Rerun's
2D views point y down (rerun issue #1387), so path entities store (n, -x): the plots
read the right way up, and a value read back from a recording is the negated y.
"""

from __future__ import annotations

import errno
import os
import shutil
import uuid
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from depi import storage
from depi.problem import Observations
from depi.sampler import Trace

APP_ID = "depi"
COLORS = {"path": (230, 140, 30), "mean": (40, 170, 40), "band": (220, 60, 60), "truth": (20, 20, 20),
          "obs": (40, 90, 220)}  # fmt: skip


def recording_id(experiment: str, chain: int) -> str:
    return f"{experiment}-chain{chain:02d}"


def component_name(a: int) -> str:
    return f"x{a:02d}"


def _strip(n: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(points, 2) float32: (n, -x), so that rerun's y-down 2D view shows x upwards."""
    return np.column_stack([n, -np.asarray(x)]).astype(np.float32)


def blueprint(obs: Observations, truth: np.ndarray | None, param_names) -> rrb.Blueprint:
    """A grid of path panels (one per component) beside the scalar plots."""
    values = obs.y[obs.mask] if truth is None else np.concatenate([obs.y[obs.mask], truth[: obs.m + 1].ravel()])
    lo, hi = float(values.min()), float(values.max())
    pad = 0.1 * (hi - lo)
    bounds = rrb.VisualBounds2D(x_range=[0.0, float(obs.m)], y_range=[-hi - pad, -lo + pad])
    panels = [
        rrb.Spatial2DView(
            name=component_name(a),
            origin="/",
            contents=[f"{kind}/{component_name(a)}/**" for kind in ("truth", "obs", "band", "mean", "paths")],
            visual_bounds=bounds,
        )
        for a in range(obs.D)
    ]
    whole = rrb.VisibleTimeRange("sweep", start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())
    axis = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                 end=rrb.TimeRangeBoundary.infinite()))  # fmt: skip

    def series(name, origin, **kw):
        return rrb.TimeSeriesView(name=name, origin=origin, time_ranges=whole, axis_x=axis, **kw)

    scalars = rrb.Vertical(
        series("action", "scalars", contents=["scalars/action", "scalars/action_measurement", "scalars/action_model"]),
        series("acceptance", "scalars/accept"),
        series("beta", "scalars/beta"),
        series("parameters", "scalars/params"),
    )
    return rrb.Blueprint(rrb.Horizontal(rrb.Grid(*panels), scalars, column_shares=[3, 1]), collapse_panels=True)


def _static_context(rec: rr.RecordingStream, n: np.ndarray, obs: Observations, truth: np.ndarray | None) -> None:
    for a in range(obs.D):
        name = component_name(a)
        if truth is not None:
            rec.log(f"truth/{name}", rr.LineStrips2D([_strip(n, truth[: len(n), a])], colors=[COLORS["truth"]],
                                                     radii=[-1.0]), static=True)  # fmt: skip
        mask = obs.mask[:, a]
        if mask.any():
            rec.log(f"obs/{name}", rr.Points2D(_strip(n[mask], obs.y[mask, a]), colors=[COLORS["obs"]],
                                               radii=[-3.0]), static=True)  # fmt: skip


def _strip_columns(entity, rec, sweeps, n, series, color) -> None:
    """One line strip per row: ``series : (rows, points)`` at ``sweeps : (rows,)``."""
    strips = [_strip(n, row) for row in series]
    cols = rr.LineStrips2D.columns(strips=strips, colors=[color] * len(strips), radii=[-1.0] * len(strips))
    rec.send_columns(entity, indexes=[rr.TimeColumn("sweep", sequence=sweeps)], columns=cols.partition([1] * len(strips)))


def write(
    path: str | os.PathLike,
    *,
    experiment: str,
    chain: int,
    obs: Observations,
    truth: np.ndarray | None,
    traces: list[Trace],
    param_names,
) -> None:
    """Write a chain's recording to ``path`` from the traces of its jobs, in order (the
    burn-in, then every chunk), atomically: a temporary file renamed into place when
    complete and read back whole. A write error (a full disk) is raised naming the file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with storage.writer_lock(path):  # one writer; a killed writer's leftovers are ours to remove
        for stale in path.parent.glob(f".{path.name}.tmp-*"):
            stale.unlink()
        _write(path, experiment, chain, obs, truth, traces, param_names)


def _write(path: Path, experiment, chain, obs, truth, traces, param_names) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{uuid.uuid4().hex[:8]}")
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id(experiment, chain), send_properties=False)
    try:
        try:
            rec.save(tmp)
            rec.send_blueprint(blueprint(obs, truth, param_names))
            t = np.arange(obs.m + 1, dtype=float)  # time steps, see the module docstring
            _static_context(rec, t, obs, truth)
            for trace in traces:
                _log_trace(rec, trace, obs, t, param_names)
            rec.flush()
            rr.disconnect(recording=rec)
            _check_readable(tmp)
        except Exception as exc:
            raise _write_error(exc, tmp, path) from exc
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _log_trace(rec: rr.RecordingStream, trace: Trace, obs: Observations, t: np.ndarray, param_names) -> None:
    _scalars(rec, trace, obs, param_names)
    if trace.snap_sweep.size:
        for a in range(obs.D):
            _strip_columns(f"paths/{component_name(a)}", rec, trace.snap_sweep, t, trace.snap_path[:, :, a],
                           COLORS["path"])  # fmt: skip
    if trace.mom_sweep.size:
        for a in range(obs.D):
            name = component_name(a)
            mean, rms = trace.mom_mean[:, :, a], trace.mom_rms[:, :, a]
            _strip_columns(f"mean/{name}", rec, trace.mom_sweep, t, mean, COLORS["mean"])
            _strip_columns(f"band/{name}/lower", rec, trace.mom_sweep, t, mean - rms, COLORS["band"])
            _strip_columns(f"band/{name}/upper", rec, trace.mom_sweep, t, mean + rms, COLORS["band"])


def _check_readable(tmp: Path) -> None:
    """Rerun writes in a background thread and may not raise on a failed write: read
    the file back whole."""
    import rerun.chunk as rc

    for _ in rc.RrdReader(str(tmp)).stream():
        pass


def _write_error(exc: Exception, tmp: Path, path: Path) -> OSError:
    """The error of a failed recording write, naming the file and, when the disk is
    full (rerun only logs ENOSPC from its writer thread), saying so."""
    free = shutil.disk_usage(tmp.parent).free
    full = free < 4 << 20
    code = errno.ENOSPC if full else getattr(exc, "errno", None) or errno.EIO
    reason = f"{os.strerror(errno.ENOSPC)} ({free / 1e6:.2f} MB free)" if full else f"{free / 1e6:.0f} MB free"
    return OSError(code, f"writing the recording {path} failed: {type(exc).__name__}: {exc}; {reason}")


def _scalars(rec: rr.RecordingStream, trace: Trace, obs: Observations, param_names) -> None:
    if not trace.trace_sweep.size:
        return
    index = [rr.TimeColumn("sweep", sequence=trace.trace_sweep)]

    def send(entity, values):
        rec.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=np.asarray(values, float)))

    send("scalars/action", trace.action_meas + trace.action_model)
    send("scalars/action_measurement", trace.action_meas)
    send("scalars/action_model", trace.action_model)
    send("scalars/beta", trace.beta)
    observed = obs.mask.any(axis=0)
    sites = np.array([observed.sum() * (obs.m + 1), (~observed).sum() * (obs.m + 1), len(param_names)], float)
    accept = np.nan_to_num(trace.accept)
    send("scalars/accept/overall", accept @ sites / sites.sum())
    for c, name in enumerate(("observed", "unobserved", "parameters")):
        if sites[c] > 0:
            send(f"scalars/accept/{name}", trace.accept[:, c])
    for k, name in enumerate(param_names):
        send(f"scalars/params/{name}", trace.params[:, k])
