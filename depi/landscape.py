"""The action landscape: relax A0 from many random starts and count the minima reached.

The paper's Figure 1: for L observed components, A0(X_final) of 100 relaxations
(:func:`depi.relax.relax`) from random paths. If the lowest minimum is far below all
others, L observations are enough for the path integral to be dominated by one basin.
"""

from __future__ import annotations

import numpy as np

__all__ = ["distinct_minima", "fraction_at_lowest"]


def distinct_minima(actions, atol: float = 0.01, rtol: float = 1e-6) -> int:
    """Number of distinct values among final actions: sorted, a gap larger than
    ``atol + rtol |A|`` starts a new minimum."""
    a = np.sort(np.asarray(actions, dtype=float))
    if a.size == 0:
        return 0
    return int(1 + np.sum(np.diff(a) > atol + rtol * np.abs(a[1:])))


def fraction_at_lowest(actions, atol: float = 0.01, rtol: float = 1e-6) -> float:
    a = np.asarray(actions, dtype=float)
    lowest = a.min()
    return float(np.mean(a - lowest <= atol + rtol * abs(lowest)))
