"""Multi-chain convergence diagnostics on the thinned samples: arviz's numbers.

Bulk and tail effective sample sizes and rank-normalised split R-hat (Vehtari et al.
2021) for every path value x_a(n) and every parameter, by :mod:`depi.ess` (arviz's
algorithm run on all values at once, equal to ``arviz.ess`` / ``arviz.rhat`` bit for
bit, 2-2.6 times faster); the summary reports the worst of each and where it is.
Chains sitting at clearly different action levels have found different basins: their
samples do not describe one posterior.
"""

from __future__ import annotations

import numpy as np

from depi import ess
from depi.kernels.hmc import MAX_DELTA_H
from depi.kernels.laplace import TARGET_ACCEPT


def common_draws(counts) -> int:
    """How many thinned draws of every chain the diagnostics (and ``draws.nc``) use: the
    first n of each, n the smallest chain's count (equal unless a chain was cut short)."""
    return int(min(counts))


def convergence(draws: np.ndarray, names: list[str]) -> dict:
    """Diagnostics of ``draws : (chain, draw, S)``, one name per column.

    Returns the worst bulk and tail ESS and R-hat with the name where each occurs, and
    the per-name arrays under ``ess_bulk``, ``ess_tail``, ``rhat``.
    """
    draws = np.asarray(draws, dtype=float)
    if draws.ndim != 3 or draws.shape[2] != len(names):
        raise ValueError(f"draws: need shape (chain, draw, {len(names)}), got {draws.shape}")
    if draws.shape[0] < 2 or draws.shape[1] < 4:
        raise ValueError(f"draws: need at least 2 chains of 4 draws for R-hat, got {draws.shape[:2]}")
    x = np.moveaxis(draws, 2, 0)
    bulk, tail, rhat = ess.ess_bulk(x), ess.ess_tail(x), ess.rhat(x)
    return {
        "ess_min": float(np.nanmin(bulk)), "ess_min_where": names[int(np.nanargmin(bulk))],
        "ess_tail_min": float(np.nanmin(tail)), "ess_tail_min_where": names[int(np.nanargmin(tail))],
        "rhat_max": float(np.nanmax(rhat)), "rhat_max_where": names[int(np.nanargmax(rhat))],
        "ess_bulk": bulk, "ess_tail": tail, "rhat": rhat,
    }  # fmt: skip


#: R-hat above this warns: the chains disagree (Vehtari et al. 2021).
RHAT_MAX = 1.01


def different_basins(actions, threshold: float = RHAT_MAX) -> tuple[bool, float]:
    """(verdict, R-hat): whether chains sit at different action levels, from the
    rank-normalised split R-hat of A0 over ``actions : (chain, draw)`` (the action trace
    while recording). Chains in different basins differ in A0 by far more than its
    within-chain spread and its Monte Carlo error; R-hat measures exactly that."""
    import arviz as az

    a = np.asarray(actions, dtype=float)
    if a.ndim != 2 or a.shape[0] < 2 or a.shape[1] < 4:
        return False, float("nan")
    r = float(az.rhat(a))
    return bool(r > threshold), r


def ebfmi(energy) -> float:
    """The energy Bayesian fraction of missing information of one chain from the running
    sums a gradient kernel keeps over its recorded transitions (``State.energy``: count,
    last H, sum of squared successive differences, mean, sum of squares about the mean):
    mean((H_t - H_t-1)^2) / var(H) (var with ddof 1), as ``arviz.bfmi`` computes it from
    the whole series.
    Below 0.3 the momentum resampling cannot move the chain through the energy levels
    of the posterior (heavy tails, or a chain still drifting)."""
    n, _, sq_diff, _, m2 = (float(v) for v in energy)
    if n < 3 or m2 <= 0.0:
        return float("nan")
    return (sq_diff / (n - 1.0)) / (m2 / (n - 1.0))


#: A gradient kernel's adapted step below this fraction of its initial one has collapsed.
STEP_COLLAPSE = 0.1
#: Recorded acceptance further than this from the adaptation's target is far from it.
ACCEPT_TOLERANCE = 0.15
#: E-BFMI below this warns (Betancourt 2016; Stan and ArviZ use the same threshold).
EBFMI_MIN = 0.3


def kernel_warnings(kernel: str, initial_step: float, target_accept: float, steps, accept, energies,
                    diverging=None) -> list[str]:  # fmt: skip
    """Warnings on the recording kernel of every chain: ``steps`` (chain,) its adapted
    step (gradient kernels; None for Metropolis, whose per-site steps follow each value's
    own posterior width), ``accept`` (chain,) its mean acceptance while recording (of
    the class farthest from the target), ``energies`` (chain, 5) the running sums of :func:`ebfmi`
    (None for Metropolis, which has no Hamiltonian), ``diverging`` (chain, 2): of each
    chain's kept draws, how many came from a divergent transition, and how many there are
    (None: not checked; always 0 for Metropolis)."""
    out = []
    if diverging is not None:
        div = np.asarray(diverging, dtype=np.int64).reshape(-1, 2)
        bad = np.flatnonzero(div[:, 0] > 0)
        if bad.size:
            counts = ", ".join(f"{div[c, 0]:,} of {div[c, 1]:,}" for c in bad)
            out.append(f"{kernel}: divergent transitions while recording in chain(s) {bad.tolist()} ({counts} kept "
                       f"draws; energy error above {MAX_DELTA_H:g}): trajectories there leave the region the step "
                       "suits, so the chain may under-sample it and the moments may be biased (a smaller step: "
                       "hmc_target_accept nearer 1, or the leapfrog integrator)")  # fmt: skip
    if steps is not None:
        ratio = np.asarray(steps, dtype=float) / float(initial_step)
        bad = np.flatnonzero(ratio < STEP_COLLAPSE)
        if bad.size:
            out.append(f"{kernel}: the adapted step collapsed to {np.round(ratio[bad], 4).tolist()} of its initial "
                       f"{initial_step:g} in chain(s) {bad.tolist()} (below {STEP_COLLAPSE:g}): the mass matrix "
                       "does not fit the posterior there, so the chain hardly moves")  # fmt: skip
    acc = np.asarray(accept, dtype=float)
    bad = np.flatnonzero(~(np.abs(acc - target_accept) <= ACCEPT_TOLERANCE))
    if bad.size:
        out.append(f"{kernel}: acceptance while recording {np.round(acc[bad], 3).tolist()} in chain(s) "
                   f"{bad.tolist()}, far from the target {target_accept:g} (more than {ACCEPT_TOLERANCE:g} off): "
                   "the step adapted in warm-up does not suit the recorded chain")  # fmt: skip
    if energies is not None:
        e = np.array([ebfmi(row) for row in energies])
        bad = np.flatnonzero(e < EBFMI_MIN)
        if bad.size:
            out.append(f"{kernel}: E-BFMI {np.round(e[bad], 3).tolist()} in chain(s) {bad.tolist()} (below "
                       f"{EBFMI_MIN:g}): the energy levels are explored poorly (heavy tails, or a chain still "
                       "drifting)")  # fmt: skip
    return out


def move_warnings(accepts) -> list[str]:
    """A warning where the Laplace moves' acceptance while recording (``hmc_param_moves``,
    per chain; None: none recorded, not checked) is more than ``ACCEPT_TOLERANCE`` from
    the target their scale adapted to in the warm-up (:data:`depi.kernels.laplace.TARGET_ACCEPT`)."""
    acc = np.array([np.nan if a is None else a for a in accepts], dtype=float)
    bad = np.flatnonzero(np.abs(acc - TARGET_ACCEPT) > ACCEPT_TOLERANCE)
    if not bad.size:
        return []
    return [f"hmc: the Laplace moves' acceptance while recording {np.round(acc[bad], 3).tolist()} in chain(s) "
            f"{bad.tolist()}, far from the target {TARGET_ACCEPT:g} (more than {ACCEPT_TOLERANCE:g} off): their "
            "proposal adapted in the warm-up does not suit the recorded chain (hmc_param_moves)"]  # fmt: skip
