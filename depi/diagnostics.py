"""Multi-chain convergence diagnostics on the thinned samples, computed with arviz.

Bulk and tail effective sample sizes and rank-normalised split R-hat (Vehtari et al.
2021) for every path value x_a(n) and every parameter; the summary reports the worst
of each and where it is. Chains sitting at clearly different action levels have found
different basins: their samples do not describe one posterior.
"""

from __future__ import annotations

import numpy as np


def convergence(draws: np.ndarray, names: list[str]) -> dict:
    """Diagnostics of ``draws : (chain, draw, S)``, one name per column.

    Returns the worst bulk and tail ESS and R-hat with the name where each occurs, and
    the per-name arrays under ``ess_bulk``, ``ess_tail``, ``rhat``.
    """
    import arviz as az

    draws = np.asarray(draws, dtype=float)
    if draws.ndim != 3 or draws.shape[2] != len(names):
        raise ValueError(f"draws: need shape (chain, draw, {len(names)}), got {draws.shape}")
    if draws.shape[0] < 2 or draws.shape[1] < 4:
        raise ValueError(f"draws: need at least 2 chains of 4 draws for R-hat, got {draws.shape[:2]}")
    ds = az.convert_to_dataset(draws)
    bulk = az.ess(ds, method="bulk")["x"].values
    tail = az.ess(ds, method="tail")["x"].values
    rhat = az.rhat(ds)["x"].values
    return {
        "ess_min": float(np.nanmin(bulk)), "ess_min_where": names[int(np.nanargmin(bulk))],
        "ess_tail_min": float(np.nanmin(tail)), "ess_tail_min_where": names[int(np.nanargmin(tail))],
        "rhat_max": float(np.nanmax(rhat)), "rhat_max_where": names[int(np.nanargmax(rhat))],
        "ess_bulk": bulk, "ess_tail": tail, "rhat": rhat,
    }  # fmt: skip


def different_basins(actions, threshold: float = 1.01) -> tuple[bool, float]:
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
