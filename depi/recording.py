"""Rerun recordings (.rrd) of a chain's evolving paths: all rerun logging lives here.

One recording per chain (application id ``depi``, recording id
``<experiment>-chain<CC>``); every job of the chain (the burn-in and each sampling
chunk) writes its own file with those ids, so the files open as one continuous
recording, and ``rerun rrd merge`` joins them into one. Timeline ``sweep``: the chain's
global sweep index, continuing across chunks.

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

import os
import uuid
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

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
    trace: Trace,
    param_names,
    with_blueprint: bool,
) -> None:
    """Write one job's part of a chain's recording to ``path`` (atomically: a temporary
    file renamed into place when complete)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{uuid.uuid4().hex[:8]}")
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id(experiment, chain), send_properties=False)
    try:
        rec.save(tmp)
        if with_blueprint:
            rec.send_blueprint(blueprint(obs, truth, param_names))
        t = np.arange(obs.m + 1, dtype=float)  # time steps, see the module docstring
        _static_context(rec, t, obs, truth)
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
        rec.flush()
        rr.disconnect(recording=rec)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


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


def merge(parts: list[str | os.PathLike], out: str | os.PathLike) -> None:
    """Join one chain's recordings into one file with ``rerun rrd merge`` (atomically)."""
    import subprocess
    import sys

    out = Path(out)
    tmp = out.with_name(f".{out.name}.tmp-{uuid.uuid4().hex[:8]}")
    try:
        exe = Path(sys.executable).with_name("rerun")
        cmd = [str(exe) if exe.exists() else "rerun", "rrd", "merge", *map(str, parts), "-o", str(tmp)]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
