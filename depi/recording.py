"""Rerun recordings (.rrd) of a chain's evolving paths: all rerun logging lives here.

One recording per chain (application id ``depi``, recording id
``<experiment>-chain<CC>``), written from the traces the chain's checkpoints hold (the
burn-in, then every sampling chunk) and the seeding relaxations its burn-in checkpoint
keeps, so it can always be rebuilt from them. Two timelines: ``sweep``, the chain's
global sweep index, continuing across chunks; ``seeding``, the steps of the seeding
relaxations (``burnin: relax``): 0 the random start, k = 1..L after rung k of the beta
ladder, L+1 after the final relaxation at beta = 1. All relaxations share the steps, so
they are drawn side by side.

Entities (component ``a`` as two digits from 00, relaxation ``r`` as two digits from 01, as
the burn-in's log counts them)::

    paths/xAA      the current path x_a(t) over the window, a line strip (every K sweeps)
    mean/xAA       the running conditional mean (during recording, refreshed periodically)
    band/xAA       mean - RMS and mean + RMS, two line strips
    truth/xAA      the twin truth (static)
    obs/xAA        the observations (static points)
    legend/<kind>  the path panels' legend: a labelled sample of each kind (static)
    scalars/action, scalars/action_measurement, scalars/action_model
                   A0 at beta = 1 and its two terms
    scalars/burnin/log10_action, .../log10_action_measurement, .../log10_action_model
                   the same as log10, during the burn-in only (annealing spans decades)
    scalars/beta   the annealing factor
    scalars/accept/{overall,observed,unobserved,parameters}
                   acceptance since the previous trace point
    scalars/params/<name>
    seeding/paths/xAA/rRR    relaxation r's path at each step (timeline seeding)
    seeding/log10_action/rRR log10 A0 (at beta = 1) of relaxation r at each step
    seeding/beta             the ladder's beta at each step
    seeding/summary          the relaxations' final A0, the winner first (static text)

Every kind of line has one fixed colour (:data:`COLORS`, the Okabe-Ito palette, readable
on the viewer's dark and light themes), draw order and legend name, the same in every
panel; every scalar series a fixed colour and name (:data:`SERIES`).

Path panels have model time on the horizontal axis, in time steps: n = (t - t0) / dt
(rerun's 2D views keep a 1:1 aspect ratio, and steps make the panels readable). Rerun's
2D views point y down (rerun issue #1387), so path entities store (n, -x): the plots
read the right way up, and a value read back from a recording is the negated y.
"""

from __future__ import annotations

import errno
import importlib
import os
import shutil
import uuid
from pathlib import Path

import numpy as np

from depi import storage
from depi.burnin import Seeding
from depi.problem import Observations
from depi.sampler import Trace


class _Deferred:
    """A module imported at its first use: rerun takes about 0.5 s to import, and every
    workflow job imports this module (through depi.chain), while only the recording
    jobs log anything."""

    def __init__(self, name: str):
        self._name = name

    def __getattr__(self, attr):
        return getattr(importlib.import_module(self._name), attr)


rr = _Deferred("rerun")
rrb = _Deferred("rerun.blueprint")

APP_ID = "depi"
SWEEP, SEEDING = "sweep", "seeding"  # the timelines

_BLUE, _GREEN, _PURPLE, _GREY = (0, 114, 178), (0, 158, 115), (204, 121, 167), (150, 150, 150)
_VERMILLION, _SKY, _ORANGE = (213, 94, 0), (86, 180, 233), (230, 159, 0)

#: Path panels: kind -> (colour, legend name, draw order (higher on top), radius in UI points).
#: The statistics lie on the current path, which shows where it strays from them.
KINDS = {
    "truth": (_GREY, "truth", 10.0, 2.0),
    "path": (_BLUE, "current path", 20.0, 1.0),
    "band": (_PURPLE, "mean ± RMS", 30.0, 0.75),
    "mean": (_GREEN, "running mean", 40.0, 1.0),
    "relaxation": (_SKY, "seeding relaxation", 25.0, 0.75),
    "winner": (_ORANGE, "winning relaxation", 45.0, 1.5),
    "obs": (_VERMILLION, "observations", 50.0, 3.0),
}
COLORS = {kind: v[0] for kind, v in KINDS.items()}

#: Scalar series: entity (below ``scalars/``) -> (legend name, colour).
SERIES = {
    "action": ("A0", _BLUE),
    "action_measurement": ("measurement term", _VERMILLION),
    "action_model": ("model term", _GREEN),
    "burnin/log10_action": ("log10 A0", _BLUE),
    "burnin/log10_action_measurement": ("log10 measurement term", _VERMILLION),
    "burnin/log10_action_model": ("log10 model term", _GREEN),
    "beta": ("beta", _ORANGE),
    "accept/overall": ("all values", _BLUE),
    "accept/observed": ("observed components", _VERMILLION),
    "accept/unobserved": ("unobserved components", _GREEN),
    "accept/parameters": ("parameters", _PURPLE),
}
_PARAM_COLORS = (_BLUE, _VERMILLION, _GREEN, _PURPLE, _ORANGE, _SKY, _GREY)


def recording_id(experiment: str, chain: int) -> str:
    return f"{experiment}-chain{chain:02d}"


def component_name(a: int) -> str:
    return f"x{a:02d}"


def relaxation_name(r: int) -> str:
    """Relaxation index ``r`` (from 0) as entities name it: from 1, as the burn-in log counts."""
    return f"r{r + 1:02d}"


def _strip(n: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(points, 2) float32: (n, -x), so that rerun's y-down 2D view shows x upwards."""
    return np.column_stack([n, -np.asarray(x)]).astype(np.float32)


def panel_names(obs: Observations) -> list[str]:
    """The path panels' names: the component and whether it is observed."""
    observed = obs.mask.any(axis=0)
    return [f"{component_name(a)} ({'observed' if observed[a] else 'unobserved'})" for a in range(obs.D)]


def _whole(timeline: str) -> rrb.VisibleTimeRange:
    return rrb.VisibleTimeRange(timeline, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())


def blueprint(obs: Observations, truth: np.ndarray | None, param_names, burnin: int = 0,
              seeding: Seeding | None = None) -> rrb.Blueprint:  # fmt: skip
    """A grid of path panels (one per component) above the legend and the seeding
    panels, beside the scalar plots: A0 while recording, log10 A0 during the burn-in
    (``burnin`` sweeps; none if 0), acceptance, beta, the parameters. Opens on the
    ``sweep`` timeline."""
    values = obs.y[obs.mask] if truth is None else np.concatenate([obs.y[obs.mask], truth[: obs.m + 1].ravel()])
    lo, hi = float(values.min()), float(values.max())
    pad = 0.1 * (hi - lo)
    bounds = rrb.VisualBounds2D(x_range=[0.0, float(obs.m)], y_range=[-hi - pad, -lo + pad])
    panels = [
        rrb.Spatial2DView(
            name=name,
            origin="/",
            contents=[f"{kind}/{component_name(a)}/**" for kind in ("truth", "obs", "band", "mean", "paths")]
            + [f"seeding/paths/{component_name(a)}/**"],
            visual_bounds=bounds,
        )
        for a, name in enumerate(panel_names(obs))
    ]
    legend = rrb.Spatial2DView(name="colours in the path panels", origin="/", contents=["legend/**"],
                               visual_bounds=rrb.VisualBounds2D(x_range=[-2.0, 20.0], y_range=[-0.8, 5.0]))  # fmt: skip
    infinite = rrb.TimeRangeBoundary.infinite()

    def series(name, origin, start=None, stop=None, timelines=(SWEEP,), **kw):
        """A time series panel over the whole of ``timelines`` or sweeps [start, stop]."""
        lo = infinite if start is None else rrb.TimeRangeBoundary.absolute(seq=start)
        hi = infinite if stop is None else rrb.TimeRangeBoundary.absolute(seq=stop)
        ranges = [rrb.VisibleTimeRange(SWEEP, start=lo, end=hi)] + [_whole(t) for t in timelines if t != SWEEP]
        axis = rrb.TimeAxis(view_range=rrb.TimeRange(start=lo, end=hi))
        return rrb.TimeSeriesView(name=name, origin=origin, time_ranges=ranges, axis_x=axis, **kw)

    actions = ["scalars/action", "scalars/action_measurement", "scalars/action_model"]
    scalars = [series("A0 while recording (beta = 1)", "scalars", start=burnin, contents=actions)]
    if burnin > 0:
        scalars.append(series(f"log10 A0 during the burn-in (sweeps 0-{burnin - 1})", "scalars/burnin",
                              stop=burnin - 1))  # fmt: skip
    scalars += [
        series("acceptance since the previous point", "scalars/accept"),
        series("beta (Rf -> beta Rf)", "/",
               contents=["scalars/beta", "seeding/beta"], timelines=(SWEEP, SEEDING)),
        series(f"parameters ({', '.join(param_names)})", "scalars/params"),
    ]  # fmt: skip
    bottom = [legend]
    if seeding is not None:
        bottom += [
            series("seeding: log10 A0 (timeline 'seeding')", "seeding/log10_action", timelines=(SEEDING,),
                   plot_legend=rrb.PlotLegend(visible=False)),  # up to relax_starts names: see the table
            rrb.TextDocumentView(name="seeding: which relaxation won", origin="seeding/summary"),
        ]  # fmt: skip
    left = rrb.Vertical(rrb.Grid(*panels), rrb.Horizontal(*bottom, column_shares=[4, 3, 3][: len(bottom)]),
                        row_shares=[5, 1])  # fmt: skip
    return rrb.Blueprint(rrb.Horizontal(left, rrb.Vertical(*scalars), column_shares=[3, 1]),
                         rrb.TimePanel(state="collapsed", timeline=SWEEP), collapse_panels=True)  # fmt: skip


def _legend(rec: rr.RecordingStream, seeding: bool) -> None:
    """A labelled sample of each kind of line in the path panels, in three columns."""
    kinds = [k for k in ("path", "mean", "band", "truth", "obs", "relaxation", "winner")
             if seeding or k not in ("relaxation", "winner")]  # fmt: skip
    for i, kind in enumerate(kinds):
        color, label, order, radius = KINDS[kind]
        x, y = 8.0 * (i // 3), 2.0 * (i % 3)
        if kind == "obs":
            rec.log(f"legend/{kind}", rr.Points2D([[x + 1.0, y]], colors=[color], radii=[-radius], labels=[label],
                                                  show_labels=True), static=True)  # fmt: skip
        else:
            rec.log(f"legend/{kind}", rr.LineStrips2D([[[x, y], [x + 2.0, y]]], colors=[color], radii=[-radius],
                                                      labels=[label], show_labels=True), static=True)  # fmt: skip


def _static_context(rec: rr.RecordingStream, n: np.ndarray, obs: Observations, truth: np.ndarray | None) -> None:
    for a in range(obs.D):
        name = component_name(a)
        if truth is not None:
            color, _, order, radius = KINDS["truth"]
            rec.log(f"truth/{name}", rr.LineStrips2D([_strip(n, truth[: len(n), a])], colors=[color],
                                                     radii=[-radius], draw_order=order), static=True)  # fmt: skip
        mask = obs.mask[:, a]
        if mask.any():
            color, _, order, radius = KINDS["obs"]
            rec.log(f"obs/{name}", rr.Points2D(_strip(n[mask], obs.y[mask, a]), colors=[color], radii=[-radius],
                                               draw_order=order), static=True)  # fmt: skip


def _strip_columns(entity, rec, sweeps, n, series, kind, timeline=SWEEP) -> None:
    """One line strip per row: ``series : (rows, points)`` at ``sweeps : (rows,)``, drawn
    as ``kind`` (its colour, radius and draw order)."""
    color, _, order, radius = KINDS[kind]
    series = np.asarray(series)
    k = len(series)
    # One (rows, points, 2) array: rerun converts it in one go, not strip by strip.
    strips = np.stack([np.broadcast_to(n, series.shape), -series], axis=-1).astype(np.float32)
    cols = rr.LineStrips2D.columns(strips=strips, colors=[color] * k, radii=[-radius] * k, draw_order=[order] * k)
    rec.send_columns(entity, indexes=[rr.TimeColumn(timeline, sequence=sweeps)], columns=cols.partition([1] * k))


def write(
    path: str | os.PathLike,
    *,
    experiment: str,
    chain: int,
    obs: Observations,
    truth: np.ndarray | None,
    traces: list[Trace],
    param_names,
    burnin: int = 0,
    seeding: Seeding | None = None,
) -> None:
    """Write a chain's recording to ``path`` from the traces of its jobs, in order (the
    burn-in, then every chunk), and its seeding relaxations (None: none), atomically: a
    temporary file renamed into place when complete and read back whole. ``burnin``:
    the burn-in's sweeps (``SamplerSettings.burnin_sweeps``), where recording starts. A
    write error (a full disk) is raised naming the file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with storage.writer_lock(path):  # one writer; a killed writer's leftovers are ours to remove
        for stale in path.parent.glob(f".{path.name}.tmp-*"):
            stale.unlink()
        _write(path, experiment, chain, obs, truth, traces, param_names, burnin, seeding)


def _write(path: Path, experiment, chain, obs, truth, traces, param_names, burnin, seeding) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{uuid.uuid4().hex[:8]}")
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id(experiment, chain), send_properties=False)
    try:
        try:
            rec.save(tmp)
            rec.send_blueprint(blueprint(obs, truth, param_names, burnin, seeding))
            t = np.arange(obs.m + 1, dtype=float)  # time steps, see the module docstring
            _static_context(rec, t, obs, truth)
            _legend(rec, seeding is not None)
            if seeding is not None:
                _log_seeding(rec, seeding, obs, t)
            styled = set()
            for trace in traces:
                _log_trace(rec, trace, obs, t, param_names, burnin, styled)
            rec.flush()
            rr.disconnect(recording=rec)
            _check_readable(tmp)
        except Exception as exc:
            raise _write_error(exc, tmp, path) from exc
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _log_trace(rec: rr.RecordingStream, trace: Trace, obs: Observations, t: np.ndarray, param_names,
               burnin: int, styled: set) -> None:  # fmt: skip
    _scalars(rec, trace, obs, param_names, burnin, styled)
    if trace.snap_sweep.size:
        for a in range(obs.D):
            _strip_columns(f"paths/{component_name(a)}", rec, trace.snap_sweep, t, trace.snap_path[:, :, a], "path")
    if trace.mom_sweep.size:
        for a in range(obs.D):
            name = component_name(a)
            mean, rms = trace.mom_mean[:, :, a], trace.mom_rms[:, :, a]
            _strip_columns(f"mean/{name}", rec, trace.mom_sweep, t, mean, "mean")
            _strip_columns(f"band/{name}/lower", rec, trace.mom_sweep, t, mean - rms, "band")
            _strip_columns(f"band/{name}/upper", rec, trace.mom_sweep, t, mean + rms, "band")


def seeding_series_name(r: int, winner: int, splice: int = -1) -> str:
    name = f"relaxation {r + 1}" + (" (the splice of the others)" if r == splice else "")
    return name + (": lowest A0, the chain starts here" if r == winner else "")


def _log_seeding(rec: rr.RecordingStream, seeding: Seeding, obs: Observations, t: np.ndarray) -> None:
    """Each relaxation's path and log10 A0 at every step on the ``seeding`` timeline,
    the winner drawn on top in its own colour; the final A0 of all as a table."""
    R, S = seeding.action.shape
    steps = np.arange(S)
    for r in range(R):
        kind = "winner" if r == seeding.winner else "relaxation"
        for a in range(obs.D):
            _strip_columns(f"seeding/paths/{component_name(a)}/{relaxation_name(r)}", rec, steps, t,
                           seeding.path[r, :, :, a], kind, timeline=SEEDING)  # fmt: skip
        entity = f"seeding/log10_action/{relaxation_name(r)}"
        rec.log(entity, rr.SeriesLines(colors=[KINDS[kind][0]], names=[seeding_series_name(r, seeding.winner, seeding.splice)],
                                       widths=[3.0 if r == seeding.winner else 1.0]), static=True)  # fmt: skip
        rec.send_columns(entity, indexes=[rr.TimeColumn(SEEDING, sequence=steps)],
                         columns=rr.Scalars.columns(scalars=np.log10(seeding.action[r])))  # fmt: skip
    rec.log("seeding/beta", rr.SeriesLines(colors=[_SKY], names=["beta of the seeding ladder"]), static=True)
    rec.send_columns("seeding/beta", indexes=[rr.TimeColumn(SEEDING, sequence=steps[1:])],
                     columns=rr.Scalars.columns(scalars=seeding.beta[1:]))  # fmt: skip
    rec.log("seeding/summary", rr.TextDocument(seeding_summary(seeding), media_type=rr.MediaType.MARKDOWN),
            static=True)  # fmt: skip


def seeding_summary(seeding: Seeding) -> str:
    """Markdown: the relaxations by final A0 (at beta = 1), lowest first, the winner marked."""
    final = seeding.action[:, -1]
    rows = [f"| {r + 1}{' (the splice of the others)' if r == seeding.splice else ''}"
            f"{' (winner: the chain starts here)' if r == seeding.winner else ''} | {final[r]:.2f} |"
            for r in np.argsort(final, kind="stable")]  # fmt: skip
    return (f"The chain starts from the lowest of {len(final)} relaxations. Timeline `seeding`: step 0 the random "
            f"starts, 1-{len(seeding.beta) - 2} the beta ladder, {len(seeding.beta) - 1} the final relaxation.\n\n"
            "| relaxation | final A0 |\n|---|---|\n" + "\n".join(rows) + "\n")  # fmt: skip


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


def _scalars(rec: rr.RecordingStream, trace: Trace, obs: Observations, param_names, burnin: int,
             styled: set) -> None:  # fmt: skip
    """The trace's scalar series; each series' fixed colour and legend name (static) the
    first time it is sent (``styled``: the entities styled so far)."""
    if not trace.trace_sweep.size:
        return

    def send(entity, values, sweeps=trace.trace_sweep):
        if entity not in styled:
            name, color = SERIES[entity] if entity in SERIES else _param_style(entity, param_names)
            rec.log(f"scalars/{entity}", rr.SeriesLines(colors=[color], names=[name]), static=True)
            styled.add(entity)
        rec.send_columns(f"scalars/{entity}", indexes=[rr.TimeColumn(SWEEP, sequence=sweeps)],
                         columns=rr.Scalars.columns(scalars=np.asarray(values, float)))  # fmt: skip

    terms = {"action": trace.action_meas + trace.action_model, "action_measurement": trace.action_meas,
             "action_model": trace.action_model}  # fmt: skip
    for name, values in terms.items():
        send(name, values)
    early = trace.trace_sweep < burnin
    if early.any():
        for name, values in terms.items():
            with np.errstate(divide="ignore", invalid="ignore"):
                send(f"burnin/log10_{name}", np.log10(values[early]), trace.trace_sweep[early])
    send("beta", trace.beta)
    observed = obs.mask.any(axis=0)
    sites = np.array([observed.sum() * (obs.m + 1), (~observed).sum() * (obs.m + 1), len(param_names)], float)
    accept = np.nan_to_num(trace.accept)
    send("accept/overall", accept @ sites / sites.sum())
    for c, name in enumerate(("observed", "unobserved", "parameters")):
        if sites[c] > 0:
            send(f"accept/{name}", trace.accept[:, c])
    for k, name in enumerate(param_names):
        send(f"params/{name}", trace.params[:, k])


def _param_style(entity: str, param_names) -> tuple[str, tuple]:
    name = entity.removeprefix("params/")
    return name, _PARAM_COLORS[list(param_names).index(name) % len(_PARAM_COLORS)]
