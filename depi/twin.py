"""Twin experiments: a known truth from the model itself, and noisy observations of it.

The truth is integrated with 4th-order Runge-Kutta at step dt, after ``spinup_steps``
steps from a random state (or from a given ``x0``) so it starts on the attractor, over
the assimilation window (n = 0..m) and an optional prediction window (m_pred more
steps). A model's known inputs come from seeded generators (:mod:`depi.inputs`) on the
grid t_n = n dt, n = -spinup_steps .. m + m_pred (RK4 interpolates them linearly at its
half steps). Observations are the truth plus independent N(0, sigma^2) noise, on chosen
components, at every ``obs_stride``-th time n of the assimilation window (the paper:
components 0,3,5,8,10,13,15,18 at even n). Everything is drawn from one seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from depi import inputs as input_series
from depi.models.base import Model
from depi.problem import Observations, _finite_positive, finite_number, integer, is_integral, known_inputs


@dataclass(frozen=True, eq=False)
class TwinData:
    """The data of an experiment: observations over n = 0..m and the known inputs over
    n = 0..m + m_pred; for a twin also the truth over n = 0..m + m_pred and the true
    parameters (``None`` for observations from a file: nothing is known beyond them).

    truth : (m + m_pred + 1, D) or None, on t = t0 + dt * n;  params : (K,) or None;
    obs : the observations;  inputs : (m + m_pred + 1, U).
    """

    truth: np.ndarray | None
    params: np.ndarray | None
    obs: Observations
    inputs: np.ndarray

    @property
    def steps(self) -> int:
        """m + m_pred: the last grid index with inputs (and truth)."""
        return self.inputs.shape[0] - 1

    @property
    def m_pred(self) -> int:
        return self.steps - self.obs.m

    @property
    def t(self) -> np.ndarray:
        """``(m + m_pred + 1,)`` grid times."""
        return self.obs.t0 + self.obs.dt * np.arange(self.steps + 1)


def integrate(model: Model, x0, params, dt: float, steps: int, inputs=None) -> np.ndarray:
    """RK4 trajectory ``(steps+1, D)`` from ``x0 : (D,)``, with the known inputs
    ``inputs : (steps+1, U)`` at the grid times (required if the model has inputs)."""
    x0 = np.ascontiguousarray(x0, dtype=np.float64)
    params = np.ascontiguousarray(params, dtype=np.float64)
    if params.shape != (model.K,):
        raise ValueError(f"params: {model.name} needs shape ({model.K},), got {params.shape}")
    if x0.ndim != 1:
        raise ValueError(f"x0: must have shape (D,), got {x0.shape}")
    finite_number("dt", dt)
    steps = integer("steps", steps, 0)
    u = known_inputs(model, inputs, steps + 1)
    out = np.empty((steps + 1, x0.shape[0]))
    model.kernels.rk4_trajectory(x0, params, u, model.read_table(x0.shape[0]), float(dt), int(steps), out)
    return out


def twin_inputs(model: Model, specs: dict | None, t: np.ndarray) -> np.ndarray:
    """``(len(t), U)``: each of the model's inputs from its generator in ``specs``."""
    specs = {} if specs is None else specs
    if not isinstance(specs, dict):
        raise ValueError(f"inputs: must map the model's input names to generators, got {specs!r}")
    for name in specs:
        if name not in model.input_names:
            raise ValueError(f"inputs.{name}: {model.name} has no such input (inputs: "
                             f"{', '.join(model.input_names) or 'none'})")  # fmt: skip
    for name in model.input_names:
        if name not in specs:
            raise ValueError(f"inputs.{name}: missing ({model.name} needs a generator for its known input {name})")
    u = np.empty((len(t), model.U))
    for j, name in enumerate(model.input_names):
        u[:, j] = input_series.generate(specs[name], t, name)
    return u


def make_twin(
    model: Model,
    D: int,
    params: Sequence[float],
    *,
    dt: float,
    m: int,
    m_pred: int,
    spinup_steps: int,
    sigma: float,
    observed: Sequence[int],
    obs_stride: int,
    seed: int,
    obs_until: int | None,
    x0: Sequence[float] | None,
    inputs: dict | None,
) -> TwinData:
    """Generate a truth and its noisy observations.

    The settings are :class:`depi.config.TwinConfig`'s fields, all required here: the
    paper's values are that class's defaults, written nowhere else (``TwinConfig()`` gives
    them). ``obs_until`` (None: m): the last n with observations, for sampling a window
    that extends past the data (the paper's Figure 4). The noise is drawn for every point
    of the truth, so two twins with one seed and one total length share their data.
    ``x0`` (None: a N(0, 1) draw) is the state the spin-up starts from; ``inputs`` maps
    each of the model's input names to its generator (:func:`depi.inputs.generate`).
    """
    model.check_D(D)
    D = int(D)
    given = np.asarray(params).reshape(-1)
    if given.size != model.K:
        raise ValueError(f"params: {model.name} has {model.K} parameters, got {given.tolist()}")
    for name, value in zip(model.param_names, given.tolist()):
        finite_number(f"params.{name}", value)
    params = np.asarray(params, dtype=np.float64).reshape(-1)
    _finite_positive("dt", dt)
    m, m_pred = integer("m", m, 1), integer("m_pred", m_pred, 0)
    spinup_steps, obs_stride = integer("spinup_steps", spinup_steps, 0), integer("obs_stride", obs_stride, 1)
    finite_number("sigma", sigma, "a finite number >= 0")
    if not sigma >= 0:
        raise ValueError(f"sigma: must be a finite number >= 0, got {sigma!r}")
    raw = np.asarray(observed)
    if raw.size and (raw.dtype.kind not in "iuf" or not all(is_integral(c) for c in raw.reshape(-1))):
        raise ValueError(f"observed: need integer component indices, got {raw.tolist()}")
    observed = raw.astype(np.int64).reshape(-1)
    if observed.size == 0:
        raise ValueError("observed: no observed components")
    if observed.min() < 0 or observed.max() >= D or np.unique(observed).size != observed.size:
        raise ValueError(f"observed: need distinct components in [0, {D}), got {observed.tolist()}")
    if obs_until is not None:
        if not (is_integral(obs_until) and 0 <= obs_until <= m):
            raise ValueError(f"obs_until: must be an integer in [0, m = {m}], got {obs_until!r}")
        obs_until = int(obs_until)

    start = np.asarray(x0, dtype=float).reshape(-1) if x0 is not None else None
    if start is not None and (start.shape != (D,) or not np.isfinite(start).all()):
        raise ValueError(f"x0: need {D} finite numbers (one per component), got {list(x0)!r}")
    u = twin_inputs(model, inputs, dt * np.arange(-spinup_steps, m + m_pred + 1))

    rng = np.random.default_rng(seed)
    draw = rng.normal(0.0, 1.0, size=D)  # drawn even when x0 is given: the noise stays the same
    spun = integrate(model, draw if start is None else start, params, dt, spinup_steps, u[: spinup_steps + 1])[-1]
    truth = integrate(model, spun, params, dt, m + m_pred, u[spinup_steps:])
    if not np.isfinite(truth).all():
        raise ValueError("params: the model diverged while generating the truth")
    obs_until = m if obs_until is None else obs_until
    mask = np.zeros((m + 1, D), dtype=bool)
    mask[: obs_until + 1 : obs_stride, observed] = True
    y = (truth + sigma * rng.standard_normal(truth.shape))[: m + 1]
    return TwinData(truth=truth, params=params, obs=Observations(y=np.where(mask, y, np.nan), mask=mask, dt=dt),
                    inputs=u[spinup_steps:])  # fmt: skip
