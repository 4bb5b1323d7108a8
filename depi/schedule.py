"""The sampler's settings and its schedule: the phases a chain goes through, computed once.

A chain's sweeps (or transitions; numbered globally from 0) fall into phases
(:func:`phases`), each run by one kernel of :data:`depi.kernels.KERNELS`:

==========================  ==========  ========================================  =======
phase                       kernel      when                                      adapts
==========================  ==========  ========================================  =======
annealing                   metropolis  ``burnin: paper``: ``anneal_sweeps``,       yes
                                        beta0 -> 1 (:func:`beta_at`)
settling at beta = 1        metropolis  ``burnin: paper``: ``settle_sweeps``;      yes
                                        ``relax`` with kernel metropolis too
warm-up                     the kernel  gradient kernels: ``hmc_warmup``           yes
recording                   the kernel  from :attr:`SamplerSettings.burnin_sweeps`  no
==========================  ==========  ========================================  =======

Empty phases are left out. The sampler (:func:`depi.sampler.sample`) walks them;
the cluster runtime estimates (``workflow/rules/common.smk``) price them; checkpoint
attributes report beta from them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from depi.kernels import KERNELS
from depi.kernels.common import beta_at
from depi.problem import is_number

RELAX_METHODS = ("lbfgs", "gn")  # depi.relax.relax's methods that take a beta
BURNINS = ("paper", "relax")
HMC_ADAPTATIONS = ("dual-averaging", "windows")  # the gradient kernels' warm-up step adaptation
HMC_INTEGRATORS = ("leapfrog", "split")  # kernel hmc's integrator
#: Runtime estimate of one beta step of a seeding relaxation per path value (about 0.2 s
#: at 1,620 values, a generous budget: ``benchmarks/bench_seeding.py`` measures less).
RELAX_SECONDS_PER_SITE_STEP = 0.2 / 1620
#: ... and of the Gauss-Newton factor each rung makes: about N (2D)^2 multiply-adds
#: (banded Cholesky, not vectorised: about 1 ns each).
FACTOR_SECONDS_PER_MAC = 1e-9


@dataclass(frozen=True)
class Phase:
    """Sweeps [start, stop) run by ``kernel`` (``stop`` None: the recording, open-ended).

    beta = :func:`beta_at` (s - start, beta0, anneal) (``anneal`` = 0: beta = 1); step
    sizes adapt in phases with ``adapt``; sweeps of the recording phase are recorded.
    """

    name: str
    kernel: str
    start: int
    stop: int | None
    adapt: bool
    beta0: float = 1.0
    anneal: int = 0

    @property
    def records(self) -> bool:
        return self.stop is None

    def beta(self, sweep: int) -> float:
        return float(beta_at(sweep - self.start, float(self.beta0), self.anneal))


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
    kernel : {"metropolis", "hmc", "mala", "blocks"}
        The transition kernel after burn-in (:data:`depi.kernels.KERNELS`): the paper's
        single-site Metropolis sweeps, Gauss-Newton-preconditioned HMC
        (:mod:`depi.kernels.hmc`) or MALA (:mod:`depi.kernels.mala`, one leapfrog step,
        the HMC settings but ``hmc_leapfrog``); one transition counts as one "sweep" in
        all counters.
    burnin : {"paper", "relax"}
        ``paper``: Metropolis annealing (``anneal_sweeps``) then ``settle_sweeps``.
        ``relax``: start from the lowest of ``relax_starts`` annealed relaxations of A0
        from random paths (:mod:`depi.burnin`: ``relax_ladder`` steps of beta from beta0
        to 1, ``relax_transitions`` HMC transitions at each, then ``relax_method`` to
        |grad| < ``relax_gtol``), then ``settle_sweeps`` Metropolis sweeps at beta = 1
        (kernel metropolis) or nothing (kernels hmc, mala).
    relax_splice, relax_splice_rows : int, int
        ``relax_splice`` 0: off. w > 0, with D > w (or ``relax_splice_rows`` > 0): after
        the relaxations, one more from a path spliced from them: on each tile of
        ``relax_splice_rows`` rows (0: the whole window) by w components, the relaxation
        whose terms of A0 there are lowest (:func:`depi.burnin.splice`); the chain starts
        from it where its A0 is the lowest. A wrong minimum of a large system is mostly
        right, wrong on a few stretches of components and times, and different starts go
        wrong in different places.
    relax_method : {"lbfgs", "gn"}
        The seeding's and the preconditioner's relaxation (:func:`depi.relax.relax`):
        L-BFGS-B, or damped Gauss-Newton for stiff models (the neuron model).
    hmc_warmup : int
        HMC (or MALA) transitions at the end of burn-in, adapting the leapfrog step
        towards acceptance ``hmc_target_accept`` (``hmc_adaptation``).
    hmc_leapfrog, hmc_step, hmc_jitter : int, float, float
        Leapfrog steps per transition, initial step, relative jitter of the step.
    hmc_trajectory : float
        With a value > 0, the integration time of an HMC transition after burn-in: its
        leapfrog steps are ceil(hmc_trajectory / eps0) for the adapted step eps0 (fixed
        while recording), in place of ``hmc_leapfrog``, so that a longer window or more
        components, which adapt eps0 down, do not shorten the trajectories. 0:
        ``hmc_leapfrog`` steps. The seeding's tempered transitions use ``hmc_leapfrog``.
    hmc_metric_states : int
        0: the mass matrix is the Gauss-Newton Hessian at the minimum nearest the chain
        throughout. n > 0: halfway through the warm-up it becomes the Gauss-Newton Hessian
        averaged over n states of the chain (at most ``hmc_warmup`` / 4 of them, none
        without a warm-up of 4 transitions), evenly spaced in the warm-up's second quarter
        (:func:`metric_points`): the typical set, where the chain is, not the minimum; the
        step goes on adapting to it for the warm-up's second half.
    hmc_factor_drop : float
        0: the mass matrix's factor is the whole band. d > 0: the factor leaves out the
        band's entries between components more than s positions apart within a time row,
        for the smallest s for which every entry left out is below d times its diagonal
        scale (:func:`depi.gauss_newton.factor`): on a model whose components couple
        locally the entries decay with that distance, so the factor grows as N instead
        of N D, and it is still the exact factor of a mass matrix near the Gauss-Newton
        Hessian (HMC stays exact). Where no such s exists (small D) the whole band is kept.
    hmc_param_moves : int
        Kernel hmc: n > 0 Laplace moves before every transition, random-walk steps of the
        parameters that carry the path along its conditional posterior's Gaussian
        approximation and are exact on their own (:mod:`depi.kernels.laplace`); 0: none.
    hmc_adaptation : {"dual-averaging", "windows"}
        How the warm-up adapts the leapfrog step towards ``hmc_target_accept``.
        ``dual-averaging``: after every transition, Nesterov dual averaging of the log step
        on the transition's acceptance probability (Stan's and NumPyro's rule), and the
        recording takes its averaged step; restarted where the mass matrix is remade.
        ``windows``: every ``hmc_adapt_every`` transitions, the step times exp(``adapt_gain``
        (rate - target)), and the recording takes the last window's step. The seeding's
        tempered transitions use ``windows``.
    hmc_integrator : {"leapfrog", "split"}
        Kernel hmc's integrator (:func:`depi.kernels.hmc.hmc_propose`). ``leapfrog``: the
        leapfrog in the mass matrix's metric. ``split``: the Gaussian-split integrator
        (:func:`depi.kernels.hmc.split_propose`), which solves the flow of the Gaussian
        the mass matrix and its centre describe exactly and steps only through the rest
        of A0; its step adapts to at most ``hmc_trajectory`` (which must be > 0), and a
        trajectory leaving a parameter's bounds is rejected, not reflected. MALA, the
        seeding's tempered transitions and a window running past the data (the tail
        kernel) use the leapfrog.
    blocks_rows, blocks_offsets : int, int
        Kernel blocks (:mod:`depi.kernels.blocks`): the rows of a time block, and how many
        evenly spaced shifts of the blocks' boundaries a sweep draws one of.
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
    relax_method: str = "lbfgs"
    relax_splice: int = 0
    relax_splice_rows: int = 0
    hmc_warmup: int = 1000
    hmc_leapfrog: int = 8
    hmc_step: float = 0.2
    hmc_jitter: float = 0.2
    hmc_adapt_every: int = 20
    hmc_target_accept: float = 0.8
    hmc_trajectory: float = 0.0
    hmc_metric_states: int = 0
    hmc_factor_drop: float = 0.0
    hmc_param_moves: int = 0
    hmc_adaptation: str = "windows"
    hmc_integrator: str = "leapfrog"
    blocks_rows: int = 80
    blocks_offsets: int = 4

    def __post_init__(self):
        if not isinstance(self.kernel, str) or self.kernel not in KERNELS:
            raise ValueError(f"kernel: must be one of {list(KERNELS)}, got {self.kernel!r}")
        if not isinstance(self.burnin, str) or self.burnin not in BURNINS:
            raise ValueError(f"burnin: must be one of {list(BURNINS)}, got {self.burnin!r}")
        for name in ("relax_starts", "relax_ladder", "hmc_leapfrog", "hmc_adapt_every"):
            check_int(name, getattr(self, name), 1)
        check_int("hmc_warmup", self.hmc_warmup, 0)
        check_int("hmc_metric_states", self.hmc_metric_states, 0)
        check_int("hmc_param_moves", self.hmc_param_moves, 0)
        if self.hmc_param_moves > 0 and self.kernel != "hmc":
            raise ValueError(f"hmc_param_moves: the Laplace moves are kernel hmc's, not {self.kernel}'s; set "
                             f"hmc_param_moves: 0 or kernel: hmc; got {self.hmc_param_moves!r}")  # fmt: skip
        if not isinstance(self.hmc_adaptation, str) or self.hmc_adaptation not in HMC_ADAPTATIONS:
            raise ValueError(f"hmc_adaptation: must be one of {list(HMC_ADAPTATIONS)}, got {self.hmc_adaptation!r}")
        if not isinstance(self.hmc_integrator, str) or self.hmc_integrator not in HMC_INTEGRATORS:
            raise ValueError(f"hmc_integrator: must be one of {list(HMC_INTEGRATORS)}, got {self.hmc_integrator!r}")
        check_int("relax_transitions", self.relax_transitions, 0)
        check_int("relax_splice", self.relax_splice, 0)
        check_int("relax_splice_rows", self.relax_splice_rows, 0)
        check_int("blocks_rows", self.blocks_rows, 1)
        check_int("blocks_offsets", self.blocks_offsets, 1)
        if self.blocks_offsets > self.blocks_rows:
            raise ValueError(f"blocks_offsets: must be at most blocks_rows ({self.blocks_rows}), got "
                             f"{self.blocks_offsets!r}")  # fmt: skip
        if self.kernel == "blocks" and self.hmc_adaptation != "dual-averaging":
            raise ValueError(f"hmc_adaptation: kernel blocks adapts its steps by dual averaging only, set "
                             f"hmc_adaptation: dual-averaging; got {self.hmc_adaptation!r}")  # fmt: skip
        if not isinstance(self.relax_method, str) or self.relax_method not in RELAX_METHODS:
            raise ValueError(f"relax_method: must be one of {list(RELAX_METHODS)}, got {self.relax_method!r}")
        if not (is_number(self.hmc_target_accept) and 0.0 < self.hmc_target_accept < 1.0):
            raise ValueError(f"hmc_target_accept: must be in (0, 1), got {self.hmc_target_accept!r}")
        if not (is_number(self.hmc_jitter) and 0.0 <= self.hmc_jitter < 1.0):
            raise ValueError(f"hmc_jitter: must be in [0, 1), got {self.hmc_jitter!r}")
        if not (is_number(self.hmc_factor_drop) and 0.0 <= self.hmc_factor_drop < 1.0):
            raise ValueError(f"hmc_factor_drop: must be in [0, 1), got {self.hmc_factor_drop!r}")
        if not (is_number(self.hmc_trajectory) and np.isfinite(self.hmc_trajectory) and self.hmc_trajectory >= 0.0):
            raise ValueError(f"hmc_trajectory: must be a number >= 0, got {self.hmc_trajectory!r}")
        if self.hmc_integrator == "split" and self.hmc_trajectory <= 0.0:
            raise ValueError(f"hmc_integrator: split needs an integration time, hmc_trajectory > 0; got hmc_trajectory "
                             f"{self.hmc_trajectory!r}")  # fmt: skip
        if not (is_number(self.beta0) and 0.0 < self.beta0 <= 1.0):
            raise ValueError(f"beta0: must be in (0, 1], got {self.beta0!r}")
        for name in ("anneal_sweeps", "settle_sweeps"):
            check_int(name, getattr(self, name), 0)
        for name in ("thin", "end_stride", "trace_stride", "adapt_every"):
            check_int(name, getattr(self, name), 1)
        if not (is_number(self.target_accept) and 0.0 < self.target_accept < 1.0):
            raise ValueError(f"target_accept: must be in (0, 1), got {self.target_accept!r}")
        for name in ("adapt_gain", "initial_step", "relax_gtol", "hmc_step"):
            v = getattr(self, name)
            if not (is_number(v) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a positive number, got {v!r}")

    @property
    def burnin_sweeps(self) -> int:
        """Sweeps before recording starts (the burn-in's phases)."""
        return phases(self)[-1].start

    def phase_at(self, sweep: int) -> Phase:
        """The phase sweep ``sweep`` (0-based) belongs to."""
        return next(p for p in phases(self) if p.stop is None or sweep < p.stop)

    def beta(self, sweep: int) -> float:
        """beta at a 0-based sweep index."""
        return self.phase_at(sweep).beta(sweep)

    def recorded_between(self, start: int, stop: int, stride: int) -> int:
        """How many sweeps in [start, stop) are recorded sweeps r with r % stride == 0."""
        burnin = self.burnin_sweeps
        r0 = max(start, burnin) - burnin
        r1 = stop - burnin
        if r1 <= r0:
            return 0
        return -(-r1 // stride) - (-(-r0 // stride))


def estimated_seconds(settings: SamplerSettings, sites: int, start: int, stop: int, D: int,
                      seeding: bool = True) -> float:  # fmt: skip
    """Runtime estimate of sweeps [start, stop) of a chain over ``sites`` path values of
    D components (plus the seeding relaxations when start is 0 and ``seeding``), from each
    kernel's rate; a seeding rung costs at least its ``relax_transitions`` tempered HMC
    transitions and its Gauss-Newton factor."""
    seconds = 0.0
    for p in phases(settings):
        end = stop if p.stop is None else min(stop, p.stop)
        n = max(0, end - max(start, p.start))
        seconds += n * KERNELS[p.kernel].transition_seconds(settings, sites, D)
    if seeding and start == 0 and settings.burnin == "relax":
        rung = max(sites * RELAX_SECONDS_PER_SITE_STEP,
                   settings.relax_transitions * settings.hmc_leapfrog * KERNELS["hmc"].leapfrog_seconds(sites, D)
                   + sites * (2 * D) ** 2 * FACTOR_SECONDS_PER_MAC)  # fmt: skip
        seconds += settings.relax_starts * settings.relax_ladder * rung
    return seconds


def metric_points(settings: SamplerSettings) -> tuple[tuple[int, ...], int | None]:
    """(collect, refresh): the transitions after which a gradient kernel's warm-up adds
    the Gauss-Newton Hessian at the chain's state to its running sum (``hmc_metric_states``
    of them, at most W/4, evenly spaced in the warm-up's second quarter (W/4, W/2]), and
    the one after which the average becomes the mass matrix (W/2); ((), None) without
    ``hmc_metric_states`` or a warm-up of at least 4 (the Hessian at the minimum throughout). Counted like
    :attr:`Phase.start`: the chain has done that many transitions."""
    warm = next((p for p in phases(settings) if p.name == "warm-up"), None)
    W = 0 if warm is None else warm.stop - warm.start
    q = W // 4
    n = min(int(settings.hmc_metric_states), q)  # distinct transitions of the second quarter
    if n == 0:
        return (), None
    collect = tuple(warm.start + q + (i * (W // 2 - q)) // n + 1 for i in range(n))
    return collect, warm.start + W // 2


def phases(settings: SamplerSettings) -> list[Phase]:
    """The chain's phases in order (see the module doc); the last one records."""
    out, t = [], 0

    def add(name, kernel, n, **kw):
        nonlocal t
        if n > 0:
            out.append(Phase(name, kernel, t, t + n, True, **kw))
            t += n

    s = settings
    if s.burnin == "paper":
        add("annealing", "metropolis", s.anneal_sweeps, beta0=float(s.beta0), anneal=s.anneal_sweeps)
        add("settling", "metropolis", s.settle_sweeps)
    elif s.kernel == "metropolis":
        add("settling", "metropolis", s.settle_sweeps)
    if KERNELS[s.kernel].PRECONDITIONED:
        add("warm-up", s.kernel, s.hmc_warmup)
    out.append(Phase("recording", s.kernel, t, None, False))
    return out


def splices(D: int, settings) -> bool:
    """Whether the seeding splices its relaxations (:func:`depi.burnin.splice`): ``relax_splice``
    > 0, below D or with ``relax_splice_rows`` > 0, and at least two relaxations."""
    width, rows = int(settings.relax_splice), int(settings.relax_splice_rows)
    return 0 < width and (width < D or rows > 0) and int(settings.relax_starts) >= 2


def check_int(name, value, minimum):
    """``ValueError`` naming ``name`` unless ``value`` is an int (not a bool, not a float)
    >= ``minimum``. (Stricter than :func:`depi.problem.integer`, which takes integral
    floats: schedule counts must be exact integers.)"""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name}: must be an integer >= {minimum}, got {value!r}")
