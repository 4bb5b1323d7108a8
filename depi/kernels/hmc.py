"""Kernel: Hamiltonian Monte Carlo on the whole path and parameters at once,
preconditioned by the Gauss-Newton Hessian of A0 (see :mod:`depi._jit`).

With z = (path in time-major order, the components within a row in the band's order
:attr:`Target.order <depi.kernels.common.Target>`, parameters) and a fixed factor
H = L L^T of the Gauss-Newton Hessian

    H = J^T diag(Rf_b) J + diag(measurement curvature),   J = dg/dz,

taken at one point during burn-in (:func:`gauss_newton`, :mod:`depi.kernels.banded`;
with ``hmc_factor_drop`` the exact factor of a matrix near it, whose band leaves out the
entries between distant components, :func:`depi.gauss_newton.factor`), one transition
is standard HMC with mass matrix H: momentum p ~ N(0, I) in the whitened coordinates
u = L^T z, ``n_leap`` leapfrog steps

    p -= (eps/2) L^{-1} dA0/dz;   z += eps L^{-T} p;   p -= (eps/2) L^{-1} dA0/dz,

and a Metropolis test on the energy A0(z) + |p|^2 / 2. In the right basin the posterior
is close to Gaussian with Hessian H, so in u it is close to N(0, I) and a few leapfrog
steps move every path value and parameter far (the single-site kernel's correlations
along the path are gone). The step eps is drawn uniformly in eps0 (1 +- jitter) each
transition (avoids periodic trajectories). A proposal leaving a parameter's bounds has
zero prior density and is rejected. H, eps0 and n_leap are fixed after burn-in, so the
recorded transitions leave exp(-A0) exactly invariant.

Transitions are numbered globally like sweeps. In a phase that adapts, eps0 adapts
every ``adapt_every`` towards ``target_accept`` (log-step gain ``adapt_gain``); after each
transition the shared recorder (:func:`depi.kernels.record.record_step`) records it, so
a run split into calls gives identical results. :func:`hmc_transition` is one
transition (stepping only), :func:`hmc_run` transitions and records, and
:func:`hmc_advance` transitions without recording (the tempered transitions of the
seeding relaxations, :mod:`depi.burnin`).

Kernel state (:class:`State`): eps0, the adaptation counter, the factor of H, built
at the phase's start by the orchestrator (:func:`depi.burnin.preconditioner`), and
running sums of the Hamiltonian over the recorded transitions, for the energy Bayesian
fraction of missing information (E-BFMI, :func:`depi.diagnostics.ebfmi`): the energy
of a transition is H = A0 + |p|^2/2 at its end (the accepted point and momentum, or
the start with the fresh momentum if rejected), as Stan and ArviZ define it. The
recorder keeps H and a divergence flag beside every thinned sample
(:func:`depi.kernels.record.record_energy`).

With ``hmc_param_moves`` = n > 0, each transition starts with n Laplace moves of the
parameters, the path carried along its conditional posterior (:mod:`depi.kernels.laplace`,
exact on their own), whose proposal's state is the kernel state's ``move_*`` arrays; the
energy H recorded is still the HMC part's.

Divergence (:func:`hmc_diverging`): the energy error dH at the trajectory's end exceeds
:data:`MAX_DELTA_H` = 1000 or is not finite (NaN: the model's values overflowed, or the
unobserved tail could not be re-solved, :mod:`depi.kernels.tail`), NumPyro's rule for
its fixed-length HMC (Stan's NUTS applies the same threshold at every leapfrog step;
Stan's fixed-length HMC flags none).

Bounds (:func:`reflect_drift`): a parameter that reaches its bound within a leapfrog
drift is reflected there (Neal 2011, section 5.1), in the mass matrix's metric, so the
trajectory goes on inside the bounds with its energy unchanged by the wall; only a drift
that would need more than :data:`MAX_REFLECTIONS` reflections is stopped and rejected,
without counting as divergent (the bound is the prior's wall, part of the target, not a
failure of the integrator). Rejecting every trajectory that touched a bound, as the
kernel did before, drove the warm-up's step towards 0 where the posterior leans on one
(tests/test_bounds.py: 0.00058 against 0.79 without the bound).
"""

from typing import NamedTuple

import numpy as np

from depi._jit import inline
from depi.kernels.action import gradient_into
from depi.kernels.banded import columns, rows_backward, solve_lower, solve_upper, times_upper
from depi.kernels.common import GAUSSIAN, Leapfrog, Schedule
from depi.kernels.laplace import ACCEPTED, TRIED, TUNE_SIZE, laplace_moves, mode_seconds
from depi.kernels.record import count_whole_move, record_energy, record_step
from depi.kernels.tail import (
    head_rows,
    head_target,
    tail_logdet,
    tail_refresh,
    tail_residuals,
    tail_solve,
    tail_workspace,
)

NAME = "hmc"
TEMPLATES = ("gauss_newton", "jacobian_row", "measurement_curvature", "energy_gradient", "hmc_workspace", "reflections", "reflect_drift", "hmc_start",
             "leapfrog_steps", "whitened_gradient", "split_propose", "hmc_propose", "hmc_metropolis", "hmc_metropolis_split", "hmc_alpha", "hmc_diverging",
             "hmc_commit", "hmc_transition", "dual_average", "hmc_adapt", "hmc_energy", "hmc_run", "hmc_tail_run", "hmc_advance", "hmc_find_step")  # fmt: skip
PRECONDITIONED = True
#: What the sampler builds when the phase starts: the Gauss-Newton Hessian's factor
#: (:func:`depi.burnin.preconditioner`).
MASS_MATRIX = "factor"
#: Runtime estimate (workflow/rules/common.smk): ns per path value and leapfrog step,
#: plus ns per band entry (2D per value: the two triangular solves, memory-bound once the
#: factor outgrows the caches), from ``benchmarks/bench_scaling.py`` (D = 20: 67 ns per
#: value and step, D = 100: 450, D = 200: 1,000, at m = 80); times ``hmc_leapfrog``.
NS_PER_SITE_STEP = 60.0
NS_PER_BAND_ENTRY = 2.6
#: A transition whose energy error exceeds this diverged (NumPyro's and Stan's default).
MAX_DELTA_H = 1000.0
#: The most leapfrog steps a transition with an integration time takes (NUTS's 2^10 at its
#: default tree depth): where the step has collapsed, ceil(T / eps0) would be unbounded
#: work per transition; the summary warns of the collapse.
MAX_LEAPFROG = 1024
#: The most reflections at the parameters' bounds within one drift of the leapfrog
#: (:func:`reflect_drift`); more (a step far wider than the bounds) rejects the trajectory.
MAX_REFLECTIONS = 100


class State(NamedTuple):
    """A gradient kernel's own part of the chain state (HMC and MALA)."""

    step: np.ndarray  # (1,) eps0
    accepted: np.ndarray  # (1,) int64, accepted since the last adaptation
    band: np.ndarray  # (N, w + 1) factor of the mass matrix (empty until its phase starts)
    border: np.ndarray  # (N + K, K)
    energy: np.ndarray  # (5,) recorded transitions: count, last H, sum of (H_t - H_t-1)^2, mean, sum of squares about it
    # The warm-up's sum of Gauss-Newton Hessians at the chain's states (hmc_metric_states;
    # depi.gauss_newton.gauss_newton_matrix storage; empty before the first and after the
    # mass matrix is made from it) and how many it holds.
    metric_band: np.ndarray
    metric_border: np.ndarray
    metric_count: np.ndarray
    # Dual averaging of log eps0 (hmc_adaptation: dual-averaging; :func:`hmc_adapt`): its
    # transitions t since the last restart, H-bar, the averaged log step x-bar, and mu.
    dual: np.ndarray
    # The split integrator's centre z* (``hmc_integrator: split``, :func:`hmc_propose`): the
    # point the mass matrix was made at, in z's order (empty until its phase starts), and
    # the warm-up's running sum of the states whose Hessians it averages (``hmc_metric_states``).
    centre: np.ndarray
    metric_centre: np.ndarray
    # The Laplace moves' proposal (hmc_param_moves; depi.kernels.laplace; empty without):
    # its factor F and its tuning (log scale, its average, counts).
    move_factor: np.ndarray
    move_tune: np.ndarray


DIMS = {"step": ("scalar",), "accepted": ("scalar",), "band": ("site", "band"),
        "border": ("site_or_parameter", "parameter"), "energy": ("energy_sum",), "metric_band": ("site", "band"),
        "metric_border": ("site_or_parameter", "parameter"), "metric_count": ("scalar",),
        "dual": ("dual_averaging",), "centre": ("site_or_parameter",), "metric_centre": ("site_or_parameter",),
        "move_factor": ("parameter", "parameter2"), "move_tune": ("move_tuning",)}  # fmt: skip

#: Dual averaging's constants, Stan's defaults (Hoffman & Gelman 2014, section 3.2): the
#: shrinkage gamma, the iteration offset t0 and the averaging's decay kappa.
DUAL_GAMMA, DUAL_T0, DUAL_KAPPA = 0.05, 10.0, 0.75


def init(problem, settings) -> State:
    """eps0 = ``hmc_step``; the mass matrix is built when the kernel's phase starts (and
    the Laplace moves' proposal from it, where ``hmc_param_moves`` asks for them)."""
    K = problem.K if settings.hmc_param_moves > 0 else 0
    if K and head_rows(problem.target.mask) < problem.m + 1:
        raise ValueError(f"hmc_param_moves: the Laplace moves need observations up to the window's end, but the last "
                         f"is at row {head_rows(problem.target.mask) - 1} of {problem.m}; set hmc_param_moves: 0")  # fmt: skip
    return State(np.full(1, float(settings.hmc_step)), np.zeros(1, np.int64), np.zeros((0, 0)), np.zeros((0, 0)),
                 np.zeros(5), np.zeros((0, 0)), np.zeros((0, 0)), np.zeros(1, np.int64), np.zeros(4), np.zeros(0),
                 np.zeros(0), np.zeros((K, K)), np.zeros(TUNE_SIZE if K else 0))  # fmt: skip


def find_step(problem, settings, path, params, state: State, rng, rows: int) -> None:
    """With ``hmc_adaptation: dual-averaging``, eps0 from Stan's heuristic
    (:func:`hmc_find_step`) at the chain's point, on the ``rows`` the mass matrix covers
    (HMC: the head before an unobserved tail, its residuals fixed); in place. Called where
    the warm-up starts and where it remakes the mass matrix."""
    if settings.hmc_adaptation != "dual-averaging":
        return
    target = problem.target if rows == problem.m + 1 else head_target(problem.target, rows)
    # the recorded kernel's integrator, one step
    one = leapfrog(settings, tail=rows < problem.m + 1)._replace(n=1, time=0.0, jitter=0.0)
    problem.model.kernels.hmc_find_step(np.ascontiguousarray(path[:rows]), params, state, target, one, rng)


def restart_adaptation(state: State) -> State:
    """Dual averaging started afresh from its averaged step (when the warm-up remakes the
    mass matrix: the step that suited the old one is where the new search starts, Stan's
    restart after each metric window)."""
    return end_adaptation(state)._replace(dual=np.zeros(4))


def end_adaptation(state: State) -> State:
    """At the warm-up's end: eps0 = exp(x-bar), dual averaging's averaged step (its last
    iterate, which it oscillates about, is not kept). Nothing to do without dual averaging."""
    if state.dual[0] == 0:
        return state
    return state._replace(step=np.full(1, float(np.exp(state.dual[2]))))


def tuning(settings, state: State) -> dict:
    """What the diagnostics check of this kernel (:func:`depi.diagnostics.kernel_warnings`)."""
    tune = state.move_tune
    moves = float(tune[ACCEPTED] / tune[TRIED]) if tune.size and tune[TRIED] > 0 else None
    return {"initial_step": float(settings.hmc_step), "target_accept": float(settings.hmc_target_accept),
            "step": float(state.step[0]), "energy": np.asarray(state.energy, dtype=float),
            "move_accept": moves}  # fmt: skip


def describe(settings) -> str:
    """This kernel and its settings in a sentence (the report's front page, :mod:`depi.frontpage`)."""
    integrator = ("; the Gaussian-split integrator (the Gaussian of the mass matrix about the point it was made at "
                  "solved exactly, the steps through the rest of A0; a trajectory leaving a parameter's bounds "
                  "rejected), the step at most the integration time (the leapfrog where the window runs past the "
                  "last observation)" if settings.hmc_integrator == "split" else "")
    steps = gradient_settings(settings, settings.hmc_leapfrog, settings.hmc_trajectory,
                              "step" if integrator else "leapfrog step")  # fmt: skip
    moves = int(settings.hmc_param_moves)
    if moves:
        integrator += (f"; before every transition {moves} Laplace move{'s' if moves != 1 else ''} of the parameters "
                       "(a random-walk step, adapted in the warm-up, that carries the path along its conditional "
                       "posterior's Gaussian approximation; exact)")  # fmt: skip
    return ("Hamiltonian Monte Carlo, " + steps + integrator + "; where the window runs past the last observation, the mass matrix covers the rows up to it and the "
            "rows after it are sampled in their model-error coordinates (each transition: HMC on the rest with the "
            "tail's residuals fixed, then the residuals drawn afresh, both exact)")  # fmt: skip


def gradient_settings(settings, leapfrog: int, trajectory: float = 0.0, step_word: str = "leapfrog step") -> str:
    """The settings HMC and MALA share, as :func:`describe` words them (``step_word``:
    what one integrator step is called)."""
    method = {"lbfgs": "L-BFGS-B", "gn": "damped Gauss-Newton"}.get(settings.relax_method, settings.relax_method)
    steps = (f"ceil({trajectory:g} / eps0) {step_word}s per transition (integration time {trajectory:g})"
             if trajectory > 0 else f"{leapfrog} {step_word}{'s' if leapfrog != 1 else ''} per transition")
    n = int(settings.hmc_metric_states)
    later = (f", then halfway through the warm-up the Gauss-Newton Hessian averaged over {n} of the chain's states "
             "in its second quarter" if n > 0 else "")
    adapted = ("adapted after every transition of the warm-up by dual averaging (the recording at its averaged "
               "step" + (", restarted where the mass matrix is remade)" if n > 0 else ")")
               if settings.hmc_adaptation == "dual-averaging" else
               f"adapted every {settings.hmc_adapt_every} transitions of the warm-up (gain {settings.adapt_gain:g})")
    return (f"{steps}; mass matrix: the Gauss-Newton "
            f"Hessian of A0 at the minimum nearest the chain when the kernel's first phase starts ({method} to "
            f"|grad A0| < {settings.relax_gtol:g}){later}; step eps0 = {settings.hmc_step:g} initially, drawn in eps0 (1 +- "
            f"{settings.hmc_jitter:g}) each transition, {adapted} towards acceptance "
            f"{settings.hmc_target_accept:g}, frozen while recording")  # fmt: skip


def leapfrog_seconds(sites: int, D: int) -> float:
    """Runtime estimate of one leapfrog step over ``sites`` path values of D components."""
    return sites * (NS_PER_SITE_STEP + NS_PER_BAND_ENTRY * 2 * D) * 1e-9


def transition_seconds(settings, sites: int, D: int) -> float:
    """Runtime estimate of one transition over ``sites`` path values of D components (with
    ``hmc_trajectory``, at the initial step ``hmc_step``; the warm-up may shorten it), its
    ``hmc_param_moves`` Laplace moves included (:func:`depi.kernels.laplace.mode_seconds`)."""
    steps = leapfrog_steps(settings.hmc_leapfrog, float(settings.hmc_trajectory), float(settings.hmc_step))
    step = leapfrog_seconds(sites, D)
    moves = int(settings.hmc_param_moves)
    return steps * step + (moves + 1 if moves else 0) * mode_seconds(sites, D, step)


def schedule(settings, phase) -> Schedule:
    return Schedule(phase.start, float(phase.beta0), phase.anneal, phase.adapt, settings.hmc_adapt_every,
                    float(settings.adapt_gain), float(settings.hmc_target_accept),
                    settings.hmc_adaptation == "dual-averaging")  # fmt: skip


def leapfrog(settings, n: int | None = None, tail: bool = False) -> Leapfrog:
    """The recorded phases' trajectory settings (``hmc_leapfrog``, ``hmc_trajectory``,
    ``hmc_jitter``, and for kernel hmc ``hmc_integrator``: with ``split`` the step adapts to
    at most the integration time); with ``n``: n fixed leapfrog steps (MALA's 1, the
    seeding's ``hmc_leapfrog``). With ``tail`` (a window running past the data,
    :func:`hmc_tail_run`) the integrator is the leapfrog whatever ``hmc_integrator`` says:
    on the prediction posterior the split integrator's worst-value ESS per CPU second was
    0.68 times the leapfrog's (README: The integrator)."""
    if n is not None:
        return Leapfrog(int(n), 0.0, float(settings.hmc_jitter))
    split = settings.kernel == NAME and settings.hmc_integrator == "split" and not tail
    return Leapfrog(int(settings.hmc_leapfrog), float(settings.hmc_trajectory), float(settings.hmc_jitter), split,
                    float(settings.hmc_trajectory) if split else float("inf"))  # fmt: skip


def preconditioned_rows(target) -> int:
    """The path rows the mass matrix covers: the whole window, or the rows up to the last
    observation when the window runs past the data (:mod:`depi.kernels.tail`)."""
    return head_rows(target.mask)


def run(kernels, target, settings, sched, path, params, state, rng, s0, n, rec) -> None:
    """Transitions s0 .. s0 + n - 1 of one phase, in place, ``hmc_leapfrog`` steps each.
    With an unobserved tail the transition is :func:`hmc_tail_run`'s."""
    rows = head_rows(target.mask)
    if rows == path.shape[0]:
        moves = int(settings.hmc_param_moves) if settings.kernel == NAME else 0
        kernels.hmc_run(path, params, state, target, sched, leapfrog(settings), rng, s0, n, rec, moves,
                        state.band.shape[1] - 1)  # fmt: skip
    else:
        kernels.hmc_tail_run(path, params, state, target, head_target(target, rows), sched,
                             leapfrog(settings, tail=True), rng, s0, n, rec)  # fmt: skip


def gauss_newton(path, params, target, ridge, band, border, C):
    """The Gauss-Newton Hessian of A0 at (path, params) in bordered band storage
    (:mod:`depi.kernels.banded`): ``band : (N, w + 1)``, ``border : (N + K, K)`` (B in the
    first N rows), ``C : (K, K)``. ``ridge`` is added to the diagonal."""
    reads, Rf, hdt, u, wf, order = target.reads, target.Rf, target.hdt, target.u, target.wf, target.order
    m1, D = path.shape
    R = reads.shape[1]
    K = params.shape[0]
    N = m1 * D
    w = band.shape[1] - 1
    band[:, :] = 0.0
    border[:, :] = 0.0
    C[:, :] = 0.0
    dx0 = np.empty(R)
    dx1 = np.empty(R)
    dp0 = np.empty(K)
    dp1 = np.empty(K)
    cols = np.empty(2 * (R + 1), np.int64)
    vals = np.empty(2 * (R + 1))
    vp = np.empty(K)
    for n in range(m1 - 1):
        for b in range(D):
            # Row (n, b) of J: dg_b(n)/dz, a few path entries and every parameter.
            component_grad(path[n], params, u[n], b, reads, dx0, dp0)  # noqa: F821  (bound per model)
            component_grad(path[n + 1], params, u[n + 1], b, reads, dx1, dp1)  # noqa: F821
            rfb = Rf * wf[b]
            nnz = jacobian_row(n, b, dx0, dx1, reads, hdt, order, cols, vals)
            for k in range(K):
                vp[k] = -hdt * (dp0[k] + dp1[k])
            for i in range(nnz):
                for j in range(nnz):
                    d = cols[i] - cols[j]
                    if 0 <= d <= w:
                        band[cols[i], d] += rfb * vals[i] * vals[j]
                for k in range(K):
                    border[cols[i], k] += rfb * vals[i] * vp[k]
            for k in range(K):
                for l in range(K):
                    C[k, l] += rfb * vp[k] * vp[l]
    measurement_curvature(path, target, band)
    for i in range(N):
        band[i, 0] += ridge
    for k in range(K):
        C[k, k] += ridge


def jacobian_row(n, b, dx0, dx1, reads, hdt, order, cols, vals):
    """The path part of row (n, b) of g's Jacobian, from the model's derivatives of F_b at
    rows n (``dx0``) and n + 1 (``dx1``) over ``reads[b]``: its columns (in the band's
    order) into ``cols`` and values into ``vals``, a column read twice summed; returns
    their number."""
    R = reads.shape[1]
    D = order.shape[0]
    nnz = 0
    for t in range(2):
        for r in range(R + 1):
            if r < R:
                c = reads[b, r]
                v = -hdt * (dx0[r] if t == 0 else dx1[r])
            else:
                c = b
                v = -1.0 if t == 0 else 1.0
            col = (n + t) * D + order[c]
            found = False
            for j in range(nnz):
                if cols[j] == col:
                    vals[j] += v
                    found = True
                    break
            if not found:
                cols[nnz] = col
                vals[nnz] = v
                nnz += 1
    return nnz


def measurement_curvature(path, target, band):
    """Adds the measurement term's (Gauss-Newton) curvature to the band's diagonal."""
    y, mask, Rm, kind, order = target.y, target.mask, target.Rm, target.kind, target.order
    m1, D = path.shape
    for n in range(m1):
        for a in range(D):
            if mask[n, a]:
                if kind == GAUSSIAN:
                    band[n * D + order[a], 0] += Rm[a]
                else:  # Lorentzian: the Gauss-Newton part of its curvature
                    r = path[n, a] - y[n, a]
                    band[n * D + order[a], 0] += 4.0 * Rm[a] / (1.0 + 0.5 * Rm[a] * r * r)


def energy_gradient(z, work, target, gz):
    """A0 and its gradient ``gz`` at the flat point z (through the workspace's path and
    parameters, :func:`hmc_workspace`)."""
    path, params, Fc, g, dx, dp, gpath, gparams = work[:8]
    order = target.order
    m1, D = path.shape
    K = params.shape[0]
    N = m1 * D
    for n in range(m1):
        for a in range(D):
            path[n, a] = z[n * D + order[a]]
    for k in range(K):
        params[k] = z[N + k]
    a0 = gradient_into(path, params, target, Fc, g, dx, dp, gpath, gparams)
    for n in range(m1):
        for a in range(D):
            gz[n * D + order[a]] = gpath[n, a]
    for k in range(K):
        gz[N + k] = gparams[k]
    return a0


def hmc_workspace(m1, D, K, R, band, border):
    """Scratch arrays of a gradient kernel: (path, params, Fc, g, dx, dp, gpath, gparams,
    z, zc, gz, gc, p, v), a (2,) array: the current A0, and the energy H at the end of
    the last transition; then the mass matrix factor's two solve layouts made from
    ``band`` (:mod:`depi.kernels.banded`), the reflections at the parameters'
    bounds (:func:`reflections`), and the split integrator's whitened position w."""
    S = m1 * D + K
    cols, rowb = columns(band), rows_backward(band)
    U, Wm, c = reflections(cols, rowb, border)
    return (np.empty((m1, D)), np.empty(K), np.empty((m1, D)), np.empty((m1 - 1, D)), np.empty(R), np.empty(K),
            np.empty((m1, D)), np.empty(K), np.empty(S), np.empty(S), np.empty(S), np.empty(S), np.empty(S),
            np.empty(S), np.empty(2), cols, rowb, U, Wm, c, np.empty(S))  # fmt: skip


def reflections(cols, rowb, border):
    """What a reflection at parameter k's bound needs, for the mass matrix M = L L^T:
    ``U[k]`` = L^{-1} e_k on the K parameter rows (L is block lower triangular with the
    parameters last, so L^{-1} e_k is zero on the path), ``Wm[k]`` = M^{-1} e_k = L^{-T}
    L^{-1} e_k (all N + K coordinates) and ``c[k]`` = (M^{-1})_kk = |U[k]|^2."""
    K = border.shape[1]
    N = border.shape[0] - K
    U = np.zeros((K, K))
    Wm = np.zeros((K, N + K))
    c = np.zeros(K)
    for k in range(K):
        Wm[k, N + k] = 1.0
        solve_lower(cols, border, Wm[k])
        for i in range(K):
            U[k, i] = Wm[k, N + i]
            c[k] += U[k, i] * U[k, i]
        solve_upper(rowb, border, Wm[k])
    return U, Wm, c


@inline
def hmc_start(path, params, target, work):
    """Load the chain's point into the workspace: zc, its gradient gc and A0."""
    m1, D = path.shape
    K = params.shape[0]
    N = m1 * D
    zc, gc, a_cur = work[9], work[11], work[14]
    order = target.order
    for n in range(m1):
        for a in range(D):
            zc[n * D + order[a]] = path[n, a]
    for k in range(K):
        zc[N + k] = params[k]
    a_cur[0] = energy_gradient(zc, work, target, gc)


@inline
def leapfrog_steps(n_leap, traj, eps0):
    """Leapfrog steps of a transition: ``n_leap``, or with an integration time ``traj`` > 0
    (``hmc_trajectory``) ceil(traj / eps0), at least 1 and at most :data:`MAX_LEAPFROG`: a
    fixed time however far the warm-up adapts eps0 (Stan's static HMC, its ``int_time``). eps0 is fixed while
    recording, and with it the number of steps, so the recorded kernel is one fixed kernel."""
    if traj <= 0.0:
        return n_leap
    return max(1, min(MAX_LEAPFROG, int(np.ceil(traj / eps0 - 1e-9))))


@inline
def reflect_drift(z, p, v, eps, lo, hi, N, U, Wm, c):
    """The leapfrog's drift z += eps v (v = M^{-1} p in z's coordinates, p whitened: v =
    L^{-T} p) with the parameters kept within their bounds by reflection (Neal 2011,
    "MCMC using Hamiltonian dynamics", section 5.1): where parameter k reaches lo_k or
    hi_k, the momentum is reflected in the mass matrix's metric, p <- p - 2 (v_k / c_k)
    L^{-1} e_k, which turns v_k into -v_k (v <- v - 2 (v_k / c_k) M^{-1} e_k) and keeps
    |p|^2, and the drift goes on for the rest of eps. Each reflection is a linear
    involution of p, so the drift stays volume-preserving and reversible, the Metropolis
    test on H stays exact, and a trajectory is no longer rejected for touching a bound
    (which made the warm-up's step collapse towards 0 where the posterior leans on one).
    In place on z, p, v; False where a drift would need more than MAX_REFLECTIONS."""
    S = z.shape[0]
    K = lo.shape[0]
    left = eps
    for _ in range(MAX_REFLECTIONS + 1):
        hit = -1
        t_hit = left
        for k in range(K):
            vk = v[N + k]
            if vk > 0.0:
                t = (hi[k] - z[N + k]) / vk
            elif vk < 0.0:
                t = (lo[k] - z[N + k]) / vk
            else:
                continue
            if t < t_hit:
                t_hit = t
                hit = k
        if hit < 0:
            for i in range(S):
                z[i] += left * v[i]
            return True
        t_hit = max(t_hit, 0.0)
        for i in range(S):
            z[i] += t_hit * v[i]
        z[N + hit] = hi[hit] if v[N + hit] > 0.0 else lo[hit]
        a = 2.0 * v[N + hit] / c[hit]
        for i in range(K):
            p[N + i] -= a * U[hit, i]
        for i in range(S):
            v[i] -= a * Wm[hit, i]
        left -= t_hit
    return False


@inline
def whitened_gradient(z, work, target, gz, v, cols, border):
    """A0 at z, its gradient ``gz``, and v = L^{-1} gz: the gradient in the whitened
    momenta's coordinates, each integrator's kick (M = L L^T, the mass matrix)."""
    a = energy_gradient(z, work, target, gz)
    for i in range(v.shape[0]):
        v[i] = gz[i]
    solve_lower(cols, border, v)
    return a


def hmc_propose(state, target, leap, rng, work):
    """The leapfrog trajectory of one transition from the workspace's current point
    (``hmc_start``) to z, gz (and the workspace's path and parameters): the steps of
    ``leap`` (:class:`depi.kernels.common.Leapfrog`, :func:`leapfrog_steps`). Returns (inside,
    A0 at z, |p|^2 at the start, |p|^2 at the end). A parameter that reaches its bound
    is reflected there (:func:`reflect_drift`); ``inside`` is False only when a drift
    would take more than :data:`MAX_REFLECTIONS` reflections (the trajectory stops there
    and is rejected)."""
    N = work[0].shape[0] * work[0].shape[1]
    K = work[1].shape[0]
    S = N + K
    lo, hi = target.lo, target.hi
    border = state.border
    z, zc, gz, gc, p, v, a_cur = work[8], work[9], work[10], work[11], work[12], work[13], work[14]
    cols, rowb, U, Wm, c = work[15], work[16], work[17], work[18], work[19]
    n_leap = leapfrog_steps(leap.n, leap.time, state.step[0])
    eps = state.step[0] * (1.0 + leap.jitter * (2.0 * rng.random() - 1.0))
    kinetic0 = 0.0
    for i in range(S):
        p[i] = rng.standard_normal()
        kinetic0 += p[i] * p[i]
    if leap.split:
        return split_propose(state, target, n_leap, eps, kinetic0, work)
    for i in range(S):
        z[i] = zc[i]
        v[i] = gc[i]
    solve_lower(cols, border, v)
    for i in range(S):
        p[i] -= 0.5 * eps * v[i]
    a_new = a_cur[0]
    inside = True
    for step_i in range(n_leap):
        for i in range(S):
            v[i] = p[i]
        solve_upper(rowb, border, v)
        if not reflect_drift(z, p, v, eps, lo, hi, N, U, Wm, c):
            inside = False
            break
        a_new = whitened_gradient(z, work, target, gz, v, cols, border)
        h = eps if step_i < n_leap - 1 else 0.5 * eps
        for i in range(S):
            p[i] -= h * v[i]
    kinetic1 = 0.0
    if inside:
        for i in range(S):
            kinetic1 += p[i] * p[i]
    return inside, a_new, kinetic0, kinetic1


@inline
def split_propose(state, target, n_leap, eps, kinetic0, work):
    """:func:`hmc_propose`'s trajectory with ``hmc_integrator: split``: the Gaussian-split
    integrator (Shahbaba, Lan, Johnson & Neal 2014, "Split Hamiltonian Monte Carlo").

    In the whitened coordinates w = L^T (z - z*) about the centre z* (``state.centre``,
    the point the mass matrix M = L L^T was made at), A0 = Q + R with Q = |w|^2 / 2, the
    Gaussian that M and z* describe, and R = A0 - Q the rest. Each step is a half kick by
    R (p -= eps/2 (L^{-1} dA0/dz - w)), the flow of |p|^2/2 + Q solved exactly (a
    rotation of (w, p) by the angle eps), and another half kick. The Hamiltonian is the
    leapfrog's, A0 + |p|^2 / 2, and each part is volume-preserving and reversible, so the
    Metropolis test makes it exact; the integrator errs only through R, so where the
    posterior is near the Gaussian the step can be far larger than the leapfrog's, whose
    error comes from the whole A0 and grows with the number of values. The same two
    triangular solves per step, and one product by L^T per transition (w at its start,
    recomputed from z each transition, so a run split into calls is the same chain). A
    trajectory that takes a parameter outside its bounds is rejected there (zero prior
    density; no reflection)."""
    N = work[0].shape[0] * work[0].shape[1]
    K = work[1].shape[0]
    S = N + K
    lo, hi = target.lo, target.hi
    border, cen = state.border, state.centre
    z, zc, gz, gc, p, v, a_cur = work[8], work[9], work[10], work[11], work[12], work[13], work[14]
    cols, rowb, wv = work[15], work[16], work[20]
    for i in range(S):
        z[i] = zc[i] - cen[i]
    times_upper(cols, border, z, wv)
    for i in range(S):
        v[i] = gc[i]
    solve_lower(cols, border, v)
    for i in range(S):
        p[i] -= 0.5 * eps * (v[i] - wv[i])
    c, sn = np.cos(eps), np.sin(eps)
    a_new = a_cur[0]
    for step_i in range(n_leap):
        for i in range(S):
            wi, pi = wv[i], p[i]
            wv[i] = c * wi + sn * pi
            p[i] = c * pi - sn * wi
            v[i] = wv[i]
        solve_upper(rowb, border, v)
        for i in range(S):
            z[i] = cen[i] + v[i]
        for k in range(K):
            if not lo[k] <= z[N + k] <= hi[k]:
                return False, a_new, kinetic0, 0.0
        a_new = whitened_gradient(z, work, target, gz, v, cols, border)
        h = eps if step_i < n_leap - 1 else 0.5 * eps
        for i in range(S):
            p[i] -= h * (v[i] - wv[i])
    kinetic1 = 0.0
    for i in range(S):
        kinetic1 += p[i] * p[i]
    return True, a_new, kinetic0, kinetic1


def hmc_metropolis(inside, dH, rng):
    """The Metropolis test on the energy change dH of a trajectory that stayed inside
    the bounds (one uniform drawn only then)."""
    return hmc_metropolis_split(inside, dH, dH, rng)[0]


def hmc_metropolis_split(inside, dH, dH_int, rng):
    """:func:`hmc_metropolis` on dH, and with the same uniform whether dH_int alone (the
    integrator's part of dH) would have been accepted; returns both. (The same one
    uniform, only when ``inside``, so the chain is :func:`hmc_metropolis`'s.)"""
    if not inside:
        return False, False
    u = rng.random()  # a NaN dH fails both tests: rejected
    return dH <= 0.0 or u < np.exp(-dH), dH_int <= 0.0 or u < np.exp(-dH_int)


def hmc_diverging(inside, dH):
    """Whether a trajectory that stayed ``inside`` the parameters' bounds diverged: its
    energy error dH is above :data:`MAX_DELTA_H` or not finite."""
    return inside and not (-np.inf < dH <= MAX_DELTA_H)


def hmc_commit(path, params, work, accepted, a_new, h_end, order):
    """Keep the proposal (z, gz, its A0) if ``accepted``, note the energy ``h_end`` of the
    transition, and write the current point into ``path``, ``params`` (``order``: the
    flat coordinates' order, :attr:`depi.kernels.common.Target.order`)."""
    m1, D = path.shape
    K = params.shape[0]
    N = m1 * D
    z, zc, gz, gc, a_cur = work[8], work[9], work[10], work[11], work[14]
    a_cur[1] = h_end
    if accepted:
        a_cur[0] = a_new
        for i in range(N + K):
            zc[i] = z[i]
            gc[i] = gz[i]
    for n in range(m1):
        for a in range(D):
            path[n, a] = zc[n * D + order[a]]
    for k in range(K):
        params[k] = zc[N + k]


def hmc_transition(path, params, state, target, leap, rng, work):
    """One transition from the workspace's current point (``hmc_start``): the leapfrog
    steps of ``leap`` and the Metropolis test; the chain's ``path``, ``params`` get the
    result. Returns (whether it was accepted, whether it diverged, its acceptance
    probability :func:`hmc_alpha`)."""
    a_cur = work[14]
    inside, a_new, kinetic0, kinetic1 = hmc_propose(state, target, leap, rng, work)
    h_end = a_cur[0] + 0.5 * kinetic0
    dH = (a_new + 0.5 * kinetic1) - h_end
    accepted = hmc_metropolis(inside, dH, rng)
    if accepted:
        h_end = a_new + 0.5 * kinetic1
    hmc_commit(path, params, work, accepted, a_new, h_end, target.order)
    return accepted, hmc_diverging(inside, dH), hmc_alpha(inside, dH)


def hmc_alpha(inside, dH):
    """The Metropolis acceptance probability min(1, exp(-dH)) of a trajectory; 0 if it
    left the bounds or its energy error is not finite (dual averaging's statistic)."""
    if not inside or not np.isfinite(dH):
        return 0.0
    return 1.0 if dH <= 0.0 else np.exp(-dH)


@inline
def hmc_adapt(state, sched, s, accepted, alpha, max_step):
    """In a phase that adapts, after transition s (accepted or not; ``alpha``, its
    acceptance probability min(1, exp(-dH)), 0 outside the bounds or diverged):

    - ``sched.dual_averaging``: Nesterov dual averaging of log eps0 towards
      ``target_accept`` (Hoffman & Gelman 2014, Stan's constants :data:`DUAL_GAMMA`,
      :data:`DUAL_T0`, :data:`DUAL_KAPPA`; mu = log(10 eps0) of the step the restart
      started from): H-bar_t = (1 - 1/(t + t0)) H-bar + (target - alpha)/(t + t0),
      log eps0 = mu - sqrt(t) H-bar_t / gamma, x-bar_t = t^-kappa log eps0 + (1 -
      t^-kappa) x-bar; :func:`end_adaptation` then fixes eps0 = exp(x-bar);
    - otherwise count the acceptance and adapt eps0 every ``adapt_every`` (log-step gain
      ``adapt_gain``, the seeding's rule).

    Either way eps0 stays at most ``max_step`` (the split integrator's integration time,
    :class:`~depi.kernels.common.Leapfrog`; infinite otherwise): near a Gaussian
    posterior its acceptance stays high at any step, and the adaptation would grow it
    without bound."""
    if sched.adapt and sched.dual_averaging:
        dual_average(state.step, state.dual, sched.target_accept, alpha, max_step)
    elif sched.adapt:
        state.accepted[0] += 1 if accepted else 0
        if (s + 1) % sched.adapt_every == 0:
            rate = state.accepted[0] / sched.adapt_every
            state.step[0] = min(state.step[0] * np.exp(sched.adapt_gain * (rate - sched.target_accept)), max_step)
            state.accepted[0] = 0


@inline
def dual_average(step, d, target_accept, alpha, max_step):
    """One update of dual averaging (:func:`hmc_adapt`) of the step ``step[0]`` with its
    state ``d`` (t, H-bar, x-bar, mu) on the acceptance probability ``alpha``, in place."""
    if d[0] == 0.0:
        d[3] = np.log(10.0 * step[0])
    d[0] += 1.0
    t = d[0]
    eta = 1.0 / (t + DUAL_T0)
    d[1] = (1.0 - eta) * d[1] + eta * (target_accept - alpha)
    x = min(d[3] - np.sqrt(t) / DUAL_GAMMA * d[1], np.log(max_step))
    w = t**-DUAL_KAPPA
    d[2] = w * x + (1.0 - w) * d[2]
    step[0] = np.exp(x)


@inline
def hmc_energy(state, rec, s, h):
    """While recording (transition s from ``rec.record_from`` on): add the energy h of
    transition s to the running sums in ``state.energy`` (Welford for the variance)."""
    if s >= rec.record_from:
        e = state.energy
        n = e[0] + 1.0
        if n > 1.0:
            e[2] += (h - e[1]) ** 2
        delta = h - e[3]
        e[3] += delta / n
        e[4] += delta * (h - e[3])
        e[1] = h
        e[0] = n


def hmc_run(path, params, state, target, sched, leap, rng, s0, n_iter, rec, moves, w):
    """Transitions s0 .. s0 + n_iter - 1, recorded: ``path``, ``params``, ``state`` and
    ``rec`` in place; each starts with ``moves`` Laplace moves (:mod:`depi.kernels.laplace`;
    ``w``: the band's lower bandwidth)."""
    m1, D = path.shape
    work = hmc_workspace(m1, D, params.shape[0], target.reads.shape[1], state.band, state.border)
    hmc_start(path, params, target, work)
    for s in range(s0, s0 + n_iter):
        if moves > 0:
            laplace_moves(path, params, state, target, moves, sched.adapt, s >= rec.record_from, rng, w)
            hmc_start(path, params, target, work)
        accepted, diverging, alpha = hmc_transition(path, params, state, target, leap, rng, work)
        count_whole_move(rec.acc_window, accepted)
        hmc_adapt(state, sched, s, accepted, alpha, leap.max_step)
        hmc_energy(state, rec, s, work[14][1])
        record_energy(rec, s, work[14][1], diverging)
        record_step(rec, s, 1.0, path, params, target, work[2], work[3], False)


def hmc_tail_run(path, params, state, target, head, sched, leap, rng, s0, n_iter, rec):
    """:func:`hmc_run` for a window whose rows past ``head``'s (n0 = its last row) carry no
    observation (:mod:`depi.kernels.tail`). Each transition is two exact updates in the
    coordinates (x(0..n0), p, w), w the tail's residuals:

    1. HMC on the head (x(0..n0), p) with w fixed, the tail re-solved from w: the leapfrog
       follows A0 of the head alone (mass matrix over the head's rows), and the Metropolis
       test adds the change of L, the tail's log-Jacobian (a trajectory's dynamics need
       not be the target's to be exact, the test must);
    2. :func:`depi.kernels.tail.tail_refresh`: the tail's residuals drawn afresh.

    w and L are recomputed from the path at the start, and w after every change of the
    tail, so that a run split into calls gives identical results."""
    m1, D = path.shape
    K = params.shape[0]
    R = target.reads.shape[1]
    n0 = head.y.shape[0] - 1
    hpath = np.empty((n0 + 1, D))
    for n in range(n0 + 1):
        for a in range(D):
            hpath[n, a] = path[n, a]
    work = hmc_workspace(n0 + 1, D, K, R, state.band, state.border)
    ws = tail_workspace(D, R, K)
    w = np.empty((m1 - 1 - n0, D))
    w_new = np.empty((m1 - 1 - n0, D))
    trial = path.copy()
    Fc = np.empty((m1, D))
    g = np.empty((m1 - 1, D))
    tail_residuals(path, params, target, n0, w)
    L = tail_logdet(path, params, target, n0, ws)
    hmc_start(hpath, params, head, work)
    a_cur = work[14]
    for s in range(s0, s0 + n_iter):
        inside, a_new, kinetic0, kinetic1 = hmc_propose(state, head, leap, rng, work)
        h_end = a_cur[0] + 0.5 * kinetic0 + L
        within = inside  # the bounds (a failed tail solve is a divergence, an exit is not)
        L_new = L
        if inside:
            for a in range(D):
                trial[n0, a] = work[0][n0, a]
            L_new = tail_solve(trial, work[1], target, n0, w, ws)
            inside = np.isfinite(L_new)
        dH = (a_new + 0.5 * kinetic1 + L_new) - h_end
        # With an integration time the trajectory's length, and so the change of L, does
        # not shrink with the step: the acceptance of dH saturates (at about 0.8 on the
        # prediction posterior) and adapting on it drives the step towards 0. The step
        # then adapts on the integrator's own energy error, dH without the change of L
        # (with a fixed count of steps a smaller step also shortens the trajectory, and
        # it adapts on dH). The chain's test is on dH either way (exact).
        dH_int = (a_new + 0.5 * kinetic1) - (a_cur[0] + 0.5 * kinetic0) if leap.time > 0.0 else dH
        accepted, integrated = hmc_metropolis_split(inside, dH, dH_int, rng)
        diverging = hmc_diverging(within, dH)
        if accepted:
            h_end = a_new + 0.5 * kinetic1 + L_new
            L = L_new
            for n in range(n0 + 1, m1):
                for a in range(D):
                    path[n, a] = trial[n, a]
        hmc_commit(hpath, params, work, accepted, a_new, h_end, head.order)
        for n in range(n0 + 1):
            for a in range(D):
                path[n, a] = hpath[n, a]
        if accepted:
            tail_residuals(path, params, target, n0, w)
        refreshed, L = tail_refresh(path, params, target, n0, w, w_new, trial, ws, L, rng)
        if refreshed:
            tail_residuals(path, params, target, n0, w)
        count_whole_move(rec.acc_window, accepted)
        hmc_adapt(state, sched, s, integrated, hmc_alpha(inside, dH_int), leap.max_step)
        hmc_energy(state, rec, s, h_end)
        record_energy(rec, s, h_end, diverging)
        record_step(rec, s, 1.0, path, params, target, Fc, g, False)


def hmc_advance(path, params, state, target, sched, leap, rng, n_iter):
    """``n_iter`` transitions, not recorded (numbered from 0 for the adaptation)."""
    m1, D = path.shape
    work = hmc_workspace(m1, D, params.shape[0], target.reads.shape[1], state.band, state.border)
    hmc_start(path, params, target, work)
    for s in range(n_iter):
        accepted, _, alpha = hmc_transition(path, params, state, target, leap, rng, work)
        hmc_adapt(state, sched, s, accepted, alpha, leap.max_step)


def hmc_find_step(path, params, state, target, one, rng):
    """Stan's initial step heuristic (its ``init_stepsize``) from the chain's point, before
    dual averaging starts: one leapfrog step (``one``: 1 step, no jitter) from (path,
    params) with fresh momenta; while its acceptance exp(-dH) stays on the side of 0.8 the
    first try was on, eps0 doubles (above) or halves (below); the first eps0 past 0.8 is
    kept. The chain's point is not moved (only ``rng`` and eps0 change)."""
    m1, D = path.shape
    work = hmc_workspace(m1, D, params.shape[0], target.reads.shape[1], state.band, state.border)
    hmc_start(path, params, target, work)
    a0 = work[14][0]
    direction = 0
    for _ in range(200):
        inside, a_new, kinetic0, kinetic1 = hmc_propose(state, target, one, rng, work)
        dH = (a_new + 0.5 * kinetic1) - (a0 + 0.5 * kinetic0)
        above = inside and dH < -np.log(0.8)  # a NaN dH is below
        if direction == 0:
            direction = 1 if above else -1
        elif (direction == 1) != above:
            return
        state.step[0] *= 2.0 if direction == 1 else 0.5
        if state.step[0] >= one.max_step:  # the split integrator's largest step
            state.step[0] = one.max_step
            return
