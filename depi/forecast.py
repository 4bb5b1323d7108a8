"""Forecasts beyond the assimilation window, t > t_m, by RK4 with the model.

Ensemble: each stored end state x(m) of a recorded sweep, with that sweep's parameters,
is integrated on; the ensemble's moments at each forecast time and component estimate
the conditional distribution there. Mean forecast: the conditional-mean end state with
the mean parameters, integrated once (the paper finds it comparable).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from depi.models.base import Model
from depi.moments import Moments
from depi.problem import known_inputs


@dataclass(frozen=True, eq=False)
class Forecast:
    """Forecast over t_m + dt * (0..steps).

    ensemble : (E, steps+1, D) trajectories, one per stored end state.
    moments : Moments over the (steps+1) * D values (per time and component).
    from_mean : (steps+1, D), RK4 from the mean end state and mean parameters.
    """

    ensemble: np.ndarray
    moments: Moments
    from_mean: np.ndarray

    def field(self, name: str) -> np.ndarray:
        """``mean``, ``rms``, ``skewness`` or ``kurtosis`` as ``(steps+1, D)``."""
        return getattr(self.moments, name).reshape(self.from_mean.shape)


def forecast(
    model: Model,
    end_x: np.ndarray,
    end_params: np.ndarray,
    dt: float,
    steps: int,
    mean_x: np.ndarray | None = None,
    mean_params: np.ndarray | None = None,
    inputs: np.ndarray | None = None,
) -> Forecast:
    """Integrate the ensemble ``end_x : (E, D)`` with ``end_params : (E, K)`` for ``steps``,
    with the known inputs ``inputs : (steps+1, U)`` from t_m on (if the model has inputs).

    ``mean_x`` and ``mean_params`` default to the ensemble's own means; pass the
    chain's conditional means (from all recorded sweeps) to use those instead.
    """
    end_x = np.ascontiguousarray(end_x, dtype=np.float64)
    end_params = np.ascontiguousarray(end_params, dtype=np.float64)
    if end_x.ndim != 2 or end_x.shape[0] == 0:
        raise ValueError(f"end_x: need shape (E, D) with E >= 1, got {end_x.shape}")
    E, D = end_x.shape
    if end_params.shape != (E, model.K):
        raise ValueError(f"end_params: need shape {(E, model.K)}, got {end_params.shape}")
    if int(steps) != steps or steps < 1:
        raise ValueError(f"steps: must be an integer >= 1, got {steps!r}")
    reads = model.read_table(D)
    u = known_inputs(model, inputs, int(steps) + 1)
    out = np.empty((E, steps + 1, D))
    model.kernels.rk4_ensemble(end_x, end_params, u, reads, float(dt), int(steps), out)
    mean_x = end_x.mean(axis=0) if mean_x is None else np.ascontiguousarray(mean_x, dtype=np.float64)
    mean_params = end_params.mean(axis=0) if mean_params is None else np.ascontiguousarray(mean_params, float)
    from_mean = np.empty((steps + 1, D))
    model.kernels.rk4_trajectory(mean_x, mean_params, u, reads, float(dt), int(steps), from_mean)
    return Forecast(ensemble=out, moments=Moments.of_samples(out.reshape(E, -1)), from_mean=from_mean)
