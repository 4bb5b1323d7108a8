"""The Metropolis chain: its settings, its state, and running it for a number of sweeps.

:class:`ChainState` is everything that carries from one sweep to the next (path,
parameters, step sizes, adaptation counters, sweep counter, the RNG's bit-generator
state, moment accumulators): saving it after any sweep and loading it again continues
the chain bit-identically. :class:`Trace` is what a run of sweeps produced (thinned
samples, end states for forecasting, the action and acceptance trace); runs concatenate.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np

from depi.kernels.common import beta_at
from depi.moments import Moments
from depi.problem import Problem, is_number, random_start


@dataclass(frozen=True)
class SamplerSettings:
    """Schedule and recording settings of a chain (defaults: the paper's schedule).

    Attributes
    ----------
    beta0 : float
        Annealing starts with Rf -> beta0 Rf, in (0, 1].
    anneal_sweeps : int
        Sweeps over which beta grows geometrically from beta0 to 1.
    settle_sweeps : int
        Sweeps at beta = 1 after annealing, before recording.
    thin : int
        Every ``thin``-th recorded sweep is stored as a sample (diagnostics).
    end_stride : int
        Every ``end_stride``-th recorded sweep's x(m) and parameters are stored (forecasts).
    trace_stride : int
        The action, acceptance and parameters are traced every ``trace_stride`` sweeps.
    adapt_every : int
        During burn-in, step sizes adapt every ``adapt_every`` sweeps, each site towards
        ``target_accept`` with log-step gain ``adapt_gain``. Frozen afterwards.
    initial_step : float
        Initial proposal standard deviation of every path value and parameter.
    kernel : {"metropolis", "hmc"}
        The transition kernel after burn-in: the paper's single-site Metropolis sweeps,
        or Gauss-Newton-preconditioned HMC (:mod:`depi.kernels.hmc`); one HMC transition
        counts as one "sweep" in all counters.
    burnin : {"paper", "relax"}
        ``paper``: Metropolis annealing (``anneal_sweeps``) then ``settle_sweeps``.
        ``relax``: start from the lowest of ``relax_starts`` annealed relaxations of A0
        from random paths (:mod:`depi.burnin`: ``relax_ladder`` steps of beta from beta0
        to 1, ``relax_transitions`` HMC transitions at each, then L-BFGS-B to |grad| <
        ``relax_gtol``), then ``settle_sweeps`` Metropolis sweeps at beta = 1 (kernel
        metropolis) or nothing (kernel hmc).
    hmc_warmup : int
        HMC transitions at the end of burn-in, adapting the leapfrog step every
        ``hmc_adapt_every`` towards acceptance ``hmc_target_accept``.
    hmc_leapfrog, hmc_step, hmc_jitter : int, float, float
        Leapfrog steps per transition, initial step, relative jitter of the step.
    """

    beta0: float = 0.01
    anneal_sweeps: int = 200_000
    settle_sweeps: int = 100_000
    thin: int = 500
    end_stride: int = 100
    trace_stride: int = 100
    adapt_every: int = 100
    adapt_gain: float = 1.0
    target_accept: float = 0.4
    initial_step: float = 0.5
    kernel: str = "metropolis"
    burnin: str = "paper"
    relax_starts: int = 8
    relax_ladder: int = 20
    relax_transitions: int = 50
    relax_gtol: float = 0.1
    hmc_warmup: int = 1000
    hmc_leapfrog: int = 8
    hmc_step: float = 0.2
    hmc_jitter: float = 0.2
    hmc_adapt_every: int = 20
    hmc_target_accept: float = 0.8

    def __post_init__(self):
        if not isinstance(self.kernel, str) or self.kernel not in KERNELS:
            raise ValueError(f"kernel: must be one of {list(KERNELS)}, got {self.kernel!r}")
        if not isinstance(self.burnin, str) or self.burnin not in BURNINS:
            raise ValueError(f"burnin: must be one of {list(BURNINS)}, got {self.burnin!r}")
        for name in ("relax_starts", "relax_ladder", "hmc_leapfrog", "hmc_adapt_every"):
            _check_int(name, getattr(self, name), 1)
        _check_int("hmc_warmup", self.hmc_warmup, 0)
        _check_int("relax_transitions", self.relax_transitions, 0)
        if not (is_number(self.hmc_target_accept) and 0.0 < self.hmc_target_accept < 1.0):
            raise ValueError(f"hmc_target_accept: must be in (0, 1), got {self.hmc_target_accept!r}")
        if not (is_number(self.hmc_jitter) and 0.0 <= self.hmc_jitter < 1.0):
            raise ValueError(f"hmc_jitter: must be in [0, 1), got {self.hmc_jitter!r}")
        if not (is_number(self.beta0) and 0.0 < self.beta0 <= 1.0):
            raise ValueError(f"beta0: must be in (0, 1], got {self.beta0!r}")
        for name in ("anneal_sweeps", "settle_sweeps"):
            _check_int(name, getattr(self, name), 0)
        for name in ("thin", "end_stride", "trace_stride", "adapt_every"):
            _check_int(name, getattr(self, name), 1)
        if not (is_number(self.target_accept) and 0.0 < self.target_accept < 1.0):
            raise ValueError(f"target_accept: must be in (0, 1), got {self.target_accept!r}")
        for name in ("adapt_gain", "initial_step", "relax_gtol", "hmc_step"):
            v = getattr(self, name)
            if not (is_number(v) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a positive number, got {v!r}")

    @property
    def metropolis_anneal(self) -> int:
        """Annealing sweeps of the Metropolis burn-in (none when seeded by relaxation)."""
        return self.anneal_sweeps if self.burnin == "paper" else 0

    @property
    def metropolis_sweeps(self) -> int:
        """Metropolis sweeps of the burn-in. With kernel hmc, HMC follows them."""
        if self.kernel == "metropolis":
            return self.metropolis_anneal + self.settle_sweeps
        return self.anneal_sweeps + self.settle_sweeps if self.burnin == "paper" else 0

    @property
    def burnin_sweeps(self) -> int:
        return self.metropolis_sweeps + (self.hmc_warmup if self.kernel == "hmc" else 0)

    def beta(self, sweep: int) -> float:
        """beta at a 0-based sweep index."""
        return float(beta_at(sweep, float(self.beta0), self.metropolis_anneal))

    def recorded_between(self, start: int, stop: int, stride: int) -> int:
        """How many sweeps in [start, stop) are recorded sweeps r with r % stride == 0."""
        r0 = max(start, self.burnin_sweeps) - self.burnin_sweeps
        r1 = stop - self.burnin_sweeps
        if r1 <= r0:
            return 0
        return -(-r1 // stride) - (-(-r0 // stride))


KERNELS = ("metropolis", "hmc")
BURNINS = ("paper", "relax")


def _check_int(name, value, minimum):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name}: must be an integer >= {minimum}, got {value!r}")


@dataclass
class ChainState:
    """Everything carried from sweep to sweep; ``sweep`` sweeps have been done.

    path : (m+1, D), params : (K,), step_path : (m+1, D), step_params : (K,),
    accepted_path : (m+1, D) int64, accepted_params : (K,) int64 (adaptation counters),
    accept_window : (6,) int64 (accepted/attempted per class since the last trace point),
    rng_state : the PCG64 bit-generator state dict, moments over ((m+1) D + K) values.
    hmc_step : (1,) the HMC leapfrog step, hmc_accepted : (1,) int64 (its adaptation
    counter), precond_band : (N, 2D) and precond_border : (N + K, K), the Cholesky
    factor of the HMC mass matrix (empty until HMC starts; :mod:`depi.kernels.banded`),
    relax_actions : A0 of the seeding relaxations (empty for the paper's burn-in).
    """

    path: np.ndarray
    params: np.ndarray
    step_path: np.ndarray
    step_params: np.ndarray
    accepted_path: np.ndarray
    accepted_params: np.ndarray
    accept_window: np.ndarray
    sweep: int
    rng_state: dict
    moments: Moments
    hmc_step: np.ndarray = field(default_factory=lambda: np.full(1, np.nan))
    hmc_accepted: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))
    precond_band: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    precond_border: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    relax_actions: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def copy(self) -> ChainState:
        import copy

        return copy.deepcopy(self)


@dataclass
class Trace:
    """What a run of sweeps produced; the arrays' first axis is the record index."""

    sample_sweep: np.ndarray  # (ns,) int64
    samples_path: np.ndarray  # (ns, m+1, D)
    samples_params: np.ndarray  # (ns, K)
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
            np.zeros(ns, np.int64), np.zeros((ns, m1, D)), np.zeros((ns, K)),
            np.zeros(ne, np.int64), np.zeros((ne, D)), np.zeros((ne, K)),
            np.zeros(nt, np.int64), np.zeros(nt), np.zeros(nt), np.zeros(nt),
            np.zeros((nt, 3)), np.zeros((nt, K)),
            np.zeros(nq, np.int64), np.zeros((nq, m1, D)), np.zeros((nq, K)),
            np.zeros(nr, np.int64), np.zeros((nr, m1, D)), np.zeros((nr, m1, D)),
        )  # fmt: skip

    @classmethod
    def concat(cls, traces: list[Trace]) -> Trace:
        return cls(*(np.concatenate([getattr(t, f.name) for t in traces]) for f in fields(cls)))

    @property
    def action(self) -> np.ndarray:
        """A0 at beta = 1 at each trace point."""
        return self.action_meas + self.action_model


def _multiples(start: int, stop: int, stride: int) -> int:
    """How many s in [start, stop) have (s + 1) % stride == 0 (none if stride is 0)."""
    return stop // stride - start // stride if stride > 0 else 0


def init_state(problem: Problem, settings: SamplerSettings, seed) -> ChainState:
    """A chain's starting state from ``seed`` (int or ``numpy.random.SeedSequence``):
    :func:`random_start` drawn from the chain's own generator, or with ``burnin:
    relax`` the lowest of the relaxations from its random starts
    (:func:`depi.burnin.seed_by_relaxation`)."""
    rng = np.random.Generator(np.random.PCG64(seed))
    relax_actions = np.zeros(0)
    if settings.burnin == "relax":
        from depi.burnin import seed_by_relaxation

        path, params, relax_actions = seed_by_relaxation(problem, settings, rng)
    else:
        path, params = random_start(problem, rng)
    s = float(settings.initial_step)
    return ChainState(
        path=path,
        params=params,
        step_path=np.full_like(path, s),
        step_params=np.minimum(np.full(problem.K, s), problem.hi - problem.lo),
        accepted_path=np.zeros(path.shape, np.int64),
        accepted_params=np.zeros(problem.K, np.int64),
        accept_window=np.zeros(6, np.int64),
        sweep=0,
        rng_state=rng.bit_generator.state,
        moments=Moments.empty((problem.m + 1) * problem.D + problem.K),
        hmc_step=np.full(1, float(settings.hmc_step)),
        relax_actions=np.asarray(relax_actions, dtype=float),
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

    The work is done by the model's jitted ``run_sweeps`` kernel in blocks, so that
    ``progress`` can be called about every ``progress_seconds``; the blocks do not
    change the result, which depends only on the state and the number of sweeps.
    ``snapshot_every`` and ``moments_every`` (0: off) fill the trace's recording-only
    arrays; they do not change the chain either.
    """
    _check_int("n_sweeps", n_sweeps, 0)
    _check_int("snapshot_every", snapshot_every, 0)
    _check_int("moments_every", moments_every, 0)
    path = problem.check_path(state.path, "state.path")
    params = problem.check_params(state.params, "state.params")
    state.path, state.params = path, params
    start, stop = state.sweep, state.sweep + n_sweeps
    trace = Trace.allocate(problem, settings, start, stop, snapshot_every, moments_every)

    m1, D = problem.m + 1, problem.D
    Fc, g = np.empty((m1, D)), np.empty((m1 - 1, D))
    Fs, gs = np.empty((m1, D)), np.empty((m1 - 1, D))
    hdt = 0.5 * problem.dt
    kernels = problem.model.kernels
    kernels.fill_cache(path, params, problem.reads, hdt, Fc, g)
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = state.rng_state
    mom = state.moments
    count = np.array([mom.count], np.int64)
    zbuf = np.empty(mom.mean.shape[0])
    cursor = np.zeros(4, np.int64)
    burnin = settings.burnin_sweeps
    n_mom = 0

    block = 1000
    t_start = time.perf_counter()
    t_report = t_start
    done = start
    # Sweeps before met_end are Metropolis sweeps (all of them with kernel metropolis).
    met_end = settings.metropolis_sweeps if settings.kernel == "hmc" else stop
    while done < stop:
        n = min(block, stop - done)
        if done < met_end:
            n = min(n, met_end - done)
        if moments_every > 0 and done + n > burnin:
            # End the block where the running moments are to be copied out.
            next_copy = burnin + ((max(done, burnin) - burnin) // moments_every + 1) * moments_every
            n = min(n, next_copy - done)
        if done >= met_end and state.precond_band.size == 0:
            from depi.burnin import preconditioner

            state.precond_band, state.precond_border = preconditioner(problem, path, params, settings)
        t0 = time.perf_counter()
        if done < met_end:
            kernels.run_sweeps(
                path, params, state.step_path, state.step_params,
                state.accepted_path, state.accepted_params,
                Fc, g, Fs, gs,
                problem.y0, problem.obs.mask, problem.observed, problem.reads,
                problem.touch, problem.ntouch, problem.lo, problem.hi,
                problem.Rm, problem.Rf, hdt, problem.kind,
                float(settings.beta0), settings.metropolis_anneal, settings.metropolis_sweeps - settings.metropolis_anneal,
                settings.adapt_every, float(settings.adapt_gain), float(settings.target_accept),
                settings.thin, settings.end_stride, settings.trace_stride,
                rng, done, n,
                count, mom.mean, mom.m2, mom.m3, mom.m4, zbuf,
                trace.samples_path, trace.samples_params, trace.sample_sweep,
                trace.end_x, trace.end_params, trace.end_sweep,
                trace.trace_sweep, trace.beta, trace.action_meas, trace.action_model,
                trace.accept, trace.params,
                snapshot_every, trace.snap_sweep, trace.snap_path, trace.snap_params,
                state.accept_window, cursor,
            )  # fmt: skip
        else:
            kernels.run_hmc(
                path, params, state.hmc_step, state.hmc_accepted, state.precond_band, state.precond_border,
                problem.y0, problem.obs.mask, problem.reads, problem.lo, problem.hi,
                problem.Rm, problem.Rf, hdt, problem.kind,
                settings.hmc_leapfrog, float(settings.hmc_jitter), burnin, settings.hmc_adapt_every,
                float(settings.adapt_gain), float(settings.hmc_target_accept),
                settings.thin, settings.end_stride, settings.trace_stride,
                rng, done, n,
                count, mom.mean, mom.m2, mom.m3, mom.m4,
                trace.samples_path, trace.samples_params, trace.sample_sweep,
                trace.end_x, trace.end_params, trace.end_sweep,
                trace.trace_sweep, trace.beta, trace.action_meas, trace.action_model,
                trace.accept, trace.params,
                snapshot_every, trace.snap_sweep, trace.snap_path, trace.snap_params,
                state.accept_window, cursor,
            )  # fmt: skip
        elapsed = time.perf_counter() - t0
        done += n
        if moments_every > 0 and done > burnin and (done - burnin) % moments_every == 0:
            m_count = float(count[0])
            trace.mom_sweep[n_mom] = done - 1
            trace.mom_mean[n_mom] = mom.mean[: m1 * D].reshape(m1, D)
            trace.mom_rms[n_mom] = np.sqrt(mom.m2[: m1 * D] / m_count).reshape(m1, D)
            n_mom += 1
        # Aim for blocks of about a second, so progress and interrupts stay responsive.
        block = int(min(max(n / max(elapsed, 1e-9), 1), 1_000_000))
        now = time.perf_counter()
        if progress is not None and (now - t_report >= progress_seconds or done == stop):
            t_report = now
            i = cursor[2] - 1
            progress(
                Progress(
                    sweep=done,
                    stop=stop,
                    sweeps_per_s=(done - start) / max(now - t_start, 1e-9),
                    beta=settings.beta(done - 1),
                    accept=tuple(trace.accept[i]) if i >= 0 else (np.nan,) * 3,
                    params=params.copy(),
                    action=float(trace.action_meas[i] + trace.action_model[i]) if i >= 0 else np.nan,
                )
            )
    mom.count = int(count[0])
    state.sweep = stop
    state.rng_state = rng.bit_generator.state
    return trace
