"""A chain: its state, and running it for a number of sweeps through its phases.

:class:`ChainState` is everything that carries from one sweep to the next (path,
parameters, sweep counter, the RNG's bit-generator state, moment accumulators, the
acceptance window, and each kernel's own state: step sizes, adaptation counters, mass
matrix): saving it after any sweep and loading it again continues the chain
bit-identically. :class:`Trace` is what a run of sweeps produced (thinned samples, end
states for forecasting, the action and acceptance trace); runs concatenate.

:func:`sample` is the orchestrator: it walks the schedule's phases
(:func:`depi.schedule.phases`), builds a gradient kernel's mass matrix when its phase
starts (:func:`depi.burnin.preconditioner`), and runs each phase's kernel in blocks
with the shared recorder (:class:`depi.kernels.record.Recorder`).
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import NamedTuple

import numpy as np

from depi.burnin import (
    Seeding,
    add_to_metric,
    averaged_hessian,
    averaged_preconditioner,
    hessian_preconditioner,
    preconditioner,
    seed_by_relaxation,
)
from depi.kernels import KERNELS
from depi.kernels.record import Recorder
from depi.moments import Moments
from depi.problem import Problem, random_start
from depi.schedule import SamplerSettings, check_int, metric_points, phases

__all__ = ["ChainState", "Progress", "SamplerSettings", "Trace", "init_state", "sample"]


#: A preconditioned kernel's ``MASS_MATRIX``: what is built when its phase starts, and what
#: the warm-up's average (``hmc_metric_states``) makes of its sums.
MASS_MATRICES = {"factor": (preconditioner, averaged_preconditioner),
                 "hessian": (hessian_preconditioner, averaged_hessian)}  # fmt: skip


@dataclass
class ChainState:
    """Everything carried from sweep to sweep; ``sweep`` sweeps have been done.

    path : (m+1, D), params : (K,); accept_window : (6,) int64 (accepted/attempted per
    class since the last trace point); rng_state : the PCG64 bit-generator state dict;
    moments over ((m+1) D + K) values; relax_actions : A0 of the seeding relaxations
    (empty for the paper's burn-in); kernels : each scheduled kernel's own state by
    name (its module's ``State``, e.g. :class:`depi.kernels.metropolis.State`).
    """

    path: np.ndarray
    params: np.ndarray
    accept_window: np.ndarray
    sweep: int
    rng_state: dict
    moments: Moments
    relax_actions: np.ndarray = field(default_factory=lambda: np.zeros(0))
    kernels: dict[str, NamedTuple] = field(default_factory=dict)

    def copy(self) -> ChainState:
        return copy.deepcopy(self)


@dataclass
class Trace:
    """What a run of sweeps produced; the arrays' first axis is the record index."""

    sample_sweep: np.ndarray  # (ns,) int64
    samples_path: np.ndarray  # (ns, m+1, D)
    samples_params: np.ndarray  # (ns, K)
    sample_energy: np.ndarray  # (ns,) the gradient kernels' H of the sample's transition (NaN for Metropolis)
    sample_diverging: np.ndarray  # (ns,) bool, whether that transition diverged (False for Metropolis)
    end_sweep: np.ndarray  # (ne,) int64
    end_x: np.ndarray  # (ne, D)
    end_params: np.ndarray  # (ne, K)
    trace_sweep: np.ndarray  # (nt,) int64
    beta: np.ndarray  # (nt,)
    action_meas: np.ndarray  # (nt,) measurement term
    action_model: np.ndarray  # (nt,) model term (Rf/2) sum |g|^2 at beta = 1
    accept: np.ndarray  # (nt, 3) acceptance since the previous trace point:
    #                     observed components, unobserved components, parameters
    params: np.ndarray  # (nt, K)
    # For recordings only (empty unless asked for): path snapshots every
    # ``snapshot_every`` sweeps, and the running mean and RMS every ``moments_every``
    # recorded sweeps.
    snap_sweep: np.ndarray  # (nq,) int64
    snap_path: np.ndarray  # (nq, m+1, D)
    snap_params: np.ndarray  # (nq, K)
    mom_sweep: np.ndarray  # (nr,) int64, the last sweep included
    mom_mean: np.ndarray  # (nr, m+1, D)
    mom_rms: np.ndarray  # (nr, m+1, D)

    @classmethod
    def allocate(cls, problem: Problem, settings: SamplerSettings, start: int, stop: int,
                 snapshot_every: int = 0, moments_every: int = 0) -> Trace:  # fmt: skip
        ns = settings.recorded_between(start, stop, settings.thin)
        ne = settings.recorded_between(start, stop, settings.end_stride)
        nt = _multiples(start, stop, settings.trace_stride)
        nq = _multiples(start, stop, snapshot_every)
        nr = _multiples(max(start, settings.burnin_sweeps) - settings.burnin_sweeps,
                        max(stop, settings.burnin_sweeps) - settings.burnin_sweeps, moments_every)  # fmt: skip
        m1, D, K = problem.m + 1, problem.D, problem.K
        return cls(
            np.zeros(ns, np.int64), np.zeros((ns, m1, D)), np.zeros((ns, K)), np.full(ns, np.nan), np.zeros(ns, bool),
            np.zeros(ne, np.int64), np.zeros((ne, D)), np.zeros((ne, K)),
            np.zeros(nt, np.int64), np.zeros(nt), np.zeros(nt), np.zeros(nt),
            np.zeros((nt, 3)), np.zeros((nt, K)),
            np.zeros(nq, np.int64), np.zeros((nq, m1, D)), np.zeros((nq, K)),
            np.zeros(nr, np.int64), np.zeros((nr, m1, D)), np.zeros((nr, m1, D)),
        )  # fmt: skip

    @classmethod
    def concat(cls, traces: list[Trace]) -> Trace:
        return cls(*(np.concatenate([getattr(t, f.name) for t in traces]) for f in fields(cls)))

    def recorder(self, settings: SamplerSettings, state: ChainState, snapshot_every: int) -> Recorder:
        """The kernels' view of this trace's buffers and of the chain's accumulators."""
        mom = state.moments
        return Recorder(
            settings.burnin_sweeps, settings.thin, settings.end_stride, settings.trace_stride, snapshot_every,
            np.array([mom.count], np.int64), mom.mean, mom.m2, mom.m3, mom.m4, np.empty(mom.mean.shape[0]),
            self.sample_sweep, self.samples_path, self.samples_params, self.sample_energy, self.sample_diverging,
            self.end_sweep, self.end_x, self.end_params,
            self.trace_sweep, self.beta, self.action_meas, self.action_model, self.accept, self.params,
            self.snap_sweep, self.snap_path, self.snap_params, state.accept_window, np.zeros(4, np.int64),
        )  # fmt: skip

    @property
    def action(self) -> np.ndarray:
        """A0 at beta = 1 at each trace point."""
        return self.action_meas + self.action_model


def _multiples(start: int, stop: int, stride: int) -> int:
    """How many s in [start, stop) have (s + 1) % stride == 0 (none if stride is 0)."""
    return stop // stride - start // stride if stride > 0 else 0


def init_state(problem: Problem, settings: SamplerSettings, seed, seeding: Seeding | None = None,
               start: tuple[np.ndarray, np.ndarray] | None = None) -> ChainState:
    """A chain's starting state from ``seed`` (int or ``numpy.random.SeedSequence``):
    :func:`depi.problem.random_start` drawn from the chain's own generator, or with
    ``burnin: relax`` the lowest of the relaxations from its random starts
    (:func:`depi.burnin.seed_by_relaxation`, which fills ``seeding`` if given: each
    relaxation step by step, for the recording); each scheduled kernel's initial state.
    With ``start`` = (path, params) the chain starts there instead (copies; the
    generator draws nothing, so it is the seed's fresh generator): the benchmarks'
    chains from a given point, e.g. the minimum relaxed from the truth."""
    rng = np.random.Generator(np.random.PCG64(seed))
    names = dict.fromkeys(p.kernel for p in phases(settings))
    # Before the seeding's relaxations, so that a kernel refusing the problem does so at once.
    kernels = {name: KERNELS[name].init(problem, settings) for name in names}
    relax_actions = np.zeros(0)
    if start is not None:
        path, params = (np.array(a, dtype=float) for a in start)
        want = ((problem.m + 1, problem.D), (problem.K,))
        if (path.shape, params.shape) != want:
            raise ValueError(f"init_state: start has shapes {path.shape}, {params.shape}; the problem's are "
                             f"{want[0]}, {want[1]}")  # fmt: skip
    elif settings.burnin == "relax":
        path, params, relax_actions = seed_by_relaxation(problem, settings, rng, seeding)
    else:
        path, params = random_start(problem, rng)
    return ChainState(
        path=path,
        params=params,
        accept_window=np.zeros(6, np.int64),
        sweep=0,
        rng_state=rng.bit_generator.state,
        moments=Moments.empty((problem.m + 1) * problem.D + problem.K),
        relax_actions=np.asarray(relax_actions, dtype=float),
        kernels=kernels,
    )


@dataclass(frozen=True)
class Progress:
    """Handed to a progress callback after each block of sweeps."""

    sweep: int  # sweeps done in the chain
    stop: int  # sweep index this run ends at
    sweeps_per_s: float
    beta: float
    accept: tuple[float, float, float]  # observed, unobserved, parameters (last trace point)
    params: np.ndarray
    action: float  # A0 at beta = 1 (last trace point)


def sample(
    problem: Problem,
    settings: SamplerSettings,
    state: ChainState,
    n_sweeps: int,
    progress: Callable[[Progress], None] | None = None,
    progress_seconds: float = 10.0,
    snapshot_every: int = 0,
    moments_every: int = 0,
) -> Trace:
    """Run ``n_sweeps`` sweeps, updating ``state`` in place; return what they produced.

    Each phase's kernel runs in blocks, so that ``progress`` can be called about every
    ``progress_seconds``; the blocks do not change the result, which depends only on the
    state and the number of sweeps. ``snapshot_every`` and ``moments_every`` (0: off)
    fill the trace's recording-only arrays; they do not change the chain either.
    """
    check_int("n_sweeps", n_sweeps, 0)
    check_int("snapshot_every", snapshot_every, 0)
    check_int("moments_every", moments_every, 0)
    path = problem.check_path(state.path, "state.path")
    params = problem.check_params(state.params, "state.params")
    state.path, state.params = path, params
    start, stop = state.sweep, state.sweep + n_sweeps
    trace = Trace.allocate(problem, settings, start, stop, snapshot_every, moments_every)
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = state.rng_state
    rec = trace.recorder(settings, state, snapshot_every)
    burnin = settings.burnin_sweeps
    m1, D = problem.m + 1, problem.D
    n_mom = 0
    block = 10  # a short first block: the first rate (and progress line) comes soon on any problem size
    t_start = time.perf_counter()
    t_report = t_start
    done = start
    collect, refresh = metric_points(settings)
    metric_at = sorted(set(collect) | ({refresh} if refresh is not None else set()))
    for phase in phases(settings):
        end = stop if phase.stop is None else min(stop, phase.stop)
        if done >= end:
            continue
        kernel = KERNELS[phase.kernel]
        if kernel.PRECONDITIONED and state.kernels[phase.kernel].band.size == 0:
            rows = kernel.preconditioned_rows(problem.target)
            build = MASS_MATRICES[kernel.MASS_MATRIX][0]
            band, border, centre = build(problem, path, params, settings, rows=rows)
            state.kernels[phase.kernel] = state.kernels[phase.kernel]._replace(band=band, border=border, centre=centre)
        sched = kernel.schedule(settings, phase)
        while done < end:
            n = min(block, end - done)
            if moments_every > 0 and done + n > burnin:
                # End the block where the running moments are to be copied out.
                next_copy = burnin + ((max(done, burnin) - burnin) // moments_every + 1) * moments_every
                n = min(n, next_copy - done)
            if phase.name == "warm-up":
                # End the block where the warm-up's mass matrix takes in a state or is made.
                n = min([n] + [t - done for t in metric_at if t > done])
            if phase.name == "warm-up" and done == phase.start:
                kernel.find_step(problem, settings, path, params, state.kernels[phase.kernel], rng,
                                 kernel.preconditioned_rows(problem.target))  # fmt: skip
            t0 = time.perf_counter()
            kernel.run(problem.model.kernels, problem.target, settings, sched, path, params,
                       state.kernels[phase.kernel], rng, done, n, rec)  # fmt: skip
            elapsed = time.perf_counter() - t0
            done += n
            if phase.name == "warm-up" and done in metric_at:
                rows = kernel.preconditioned_rows(problem.target)
                if done in collect:
                    state.kernels[phase.kernel] = add_to_metric(problem, path, params, state.kernels[phase.kernel], rows)
                if done == refresh:
                    remake = MASS_MATRICES[kernel.MASS_MATRIX][1]
                    state.kernels[phase.kernel] = kernel.restart_adaptation(
                        remake(state.kernels[phase.kernel], problem, settings))
                    kernel.find_step(problem, settings, path, params, state.kernels[phase.kernel], rng, rows)
            if phase.name == "warm-up" and done == phase.stop:
                state.kernels[phase.kernel] = kernel.end_adaptation(state.kernels[phase.kernel])
            if moments_every > 0 and done > burnin and (done - burnin) % moments_every == 0:
                mom = state.moments
                trace.mom_sweep[n_mom] = done - 1
                trace.mom_mean[n_mom] = mom.mean[: m1 * D].reshape(m1, D)
                trace.mom_rms[n_mom] = np.sqrt(mom.m2[: m1 * D] / float(rec.count[0])).reshape(m1, D)
                n_mom += 1
            # Aim for blocks of about a second, so progress and interrupts stay responsive.
            block = int(min(max(n / max(elapsed, 1e-9), 1), 1_000_000))
            now = time.perf_counter()
            if progress is not None and (now - t_report >= progress_seconds or done == stop):
                t_report = now
                i = rec.cursor[2] - 1
                progress(
                    Progress(
                        sweep=done,
                        stop=stop,
                        sweeps_per_s=(done - start) / max(now - t_start, 1e-9),
                        beta=phase.beta(done - 1),
                        accept=tuple(trace.accept[i]) if i >= 0 else (np.nan,) * 3,
                        params=params.copy(),
                        action=float(trace.action_meas[i] + trace.action_model[i]) if i >= 0 else np.nan,
                    )
                )
    state.moments.count = int(rec.count[0])
    state.sweep = stop
    state.rng_state = rng.bit_generator.state
    return trace
