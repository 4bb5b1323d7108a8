"""Observations and the estimation problem they define with a model: the action A0.

A0(X, p) = measurement term over observed (n, l) at weight Rm_l
         + sum_n sum_b (Rf_b / 2) g_b(x(n), x(n+1), p)^2,
with known inputs u(t_n) entering g, and parameters uniform within bounds (a constant
inside, impossible outside). Scalar weights mean the same weight for every component.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import KW_ONLY, dataclass, replace
from functools import cached_property

import numpy as np

from depi.kernels.banded import band_order
from depi.kernels.common import MEASUREMENTS, Target
from depi.models.base import Model


def is_number(value) -> bool:
    """A real number that is not a boolean (Python or NumPy scalars, 0-d arrays)."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return value.dtype.kind in "iuf"
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def finite_number(name: str, value, rule: str = "a finite number") -> float:
    """``float(value)``, or ``ValueError`` naming ``name`` and the value if it is not a
    finite real number (booleans and strings are refused, not converted)."""
    try:
        v = float(value) if is_number(value) else None
    except OverflowError:
        v = None
    if v is None or not math.isfinite(v):
        raise ValueError(f"{name}: must be {rule}, got {value!r}")
    return v


def _finite_positive(name: str, value) -> float:
    rule = "a positive finite number"
    v = finite_number(name, value, rule)
    if v <= 0:
        raise ValueError(f"{name}: must be {rule}, got {value!r}")
    return v


def is_integral(value) -> bool:
    """An integer, or a float with an integral value (not a boolean)."""
    if not is_number(value):
        return False
    if isinstance(value, (int, np.integer)):
        return True
    v = float(value)
    return math.isfinite(v) and v.is_integer()


def integer(name: str, value, minimum: int | None = None, maximum: int | None = None) -> int:
    """``int(value)`` for an integer (or an integral float) within [minimum, maximum];
    ``ValueError`` naming ``name`` and the value otherwise (booleans are refused)."""
    if minimum is not None and maximum is not None:
        rule = f"an integer in [{minimum}, {maximum}]"
    else:
        rule = "an integer" + (f" >= {minimum}" if minimum is not None else "") + (
            f" <= {maximum}" if maximum is not None else "")  # fmt: skip
    low = minimum is not None and is_integral(value) and value < minimum
    high = maximum is not None and is_integral(value) and value > maximum
    if not is_integral(value) or low or high:
        raise ValueError(f"{name}: must be {rule}, got {value!r}")
    return int(value)


@dataclass(frozen=True, eq=False)
class Observations:
    """Observed values on the time grid t_n = t0 + n dt, n = 0..m.

    Attributes
    ----------
    y : (m+1, D) float64
        Observed values; entries where ``mask`` is False are ignored (stored as NaN).
    mask : (m+1, D) bool
        True where x_a(n) is observed.
    dt : float
        Time step.
    t0 : float
        Time of n = 0.
    """

    y: np.ndarray
    mask: np.ndarray
    dt: float
    t0: float = 0.0

    def __post_init__(self):
        kind = np.asarray(self.y).dtype.kind
        if kind in "bUSc":
            raise ValueError(f"y: must be real numbers, got an array of dtype {np.asarray(self.y).dtype}")
        y = np.array(self.y, dtype=np.float64)
        mask = np.array(self.mask)
        if y.ndim != 2 or y.shape[0] < 2:
            raise ValueError(f"y: must have shape (m+1, D) with m >= 1, got shape {y.shape}")
        if mask.shape != y.shape:
            raise ValueError(f"mask: must have the shape of y {y.shape}, got {mask.shape}")
        if mask.dtype != bool:
            if not np.isin(mask, (0, 1)).all():
                raise ValueError("mask: must be boolean (or 0/1)")
            mask = mask.astype(bool)
        if not mask.any():
            raise ValueError("mask: no observations (every entry is False)")
        bad = mask & ~np.isfinite(y)
        if bad.any():
            n, a = np.argwhere(bad)[0]
            raise ValueError(f"y: observed value y[{n}, {a}] = {y[n, a]} is not finite (mask it out)")
        y[~mask] = np.nan
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "mask", mask)
        object.__setattr__(self, "dt", _finite_positive("dt", self.dt))
        object.__setattr__(self, "t0", finite_number("t0", self.t0))

    @property
    def m(self) -> int:
        return self.y.shape[0] - 1

    @property
    def D(self) -> int:
        return self.y.shape[1]

    @property
    def t(self) -> np.ndarray:
        """``(m+1,)`` observation-grid times."""
        return self.t0 + self.dt * np.arange(self.m + 1)


@dataclass(frozen=True, eq=False)
class Problem:
    """A model, observations and the action's weights: everything A0 depends on.

    Parameters
    ----------
    model : Model
    obs : Observations
    Rm, Rf : float or sequence of D floats
        Measurement and model-error weights (> 0), keyword only (no defaults: the
        paper's are in :class:`depi.config.ActionConfig`): one for every component, or
        one per state component (Rm_l is read for observed components only, the paper's
        R_m(l); Rf_b weighs g_b, the paper's R_f(a)).
    measurement : {"gaussian", "lorentzian"}
        Keyword only.
    bounds : sequence of (low, high), optional
        Support of each parameter's uniform prior; the model's defaults if omitted.
    inputs : (m+1, U) array, optional
        The model's known inputs u at the grid times (required if the model has inputs).
    """

    model: Model
    obs: Observations
    _: KW_ONLY
    Rm: float | tuple[float, ...]
    Rf: float | tuple[float, ...]
    measurement: str
    bounds: tuple[tuple[float, float], ...] | None = None
    inputs: np.ndarray | None = None

    def __post_init__(self):
        if not isinstance(self.model, Model):
            raise ValueError(f"model: must be a depi.models.Model, got {self.model!r}")
        if not isinstance(self.obs, Observations):
            raise ValueError(f"obs: must be depi.problem.Observations, got {type(self.obs).__name__}")
        self.model.check_D(self.obs.D)
        object.__setattr__(self, "Rm", weights("Rm", self.Rm, self.obs.D))
        object.__setattr__(self, "Rf", weights("Rf", self.Rf, self.obs.D))
        object.__setattr__(self, "inputs", known_inputs(self.model, self.inputs, self.obs.m + 1))
        if not isinstance(self.measurement, str) or self.measurement not in MEASUREMENTS:
            raise ValueError(f"measurement: must be one of {sorted(MEASUREMENTS)}, got {self.measurement!r}")
        given = self.model.param_bounds if self.bounds is None else self.bounds
        try:
            given = list(given)
        except TypeError:
            raise ValueError(f"bounds: must be a sequence of (low, high) pairs, got {self.bounds!r}") from None
        if len(given) != self.model.K:
            raise ValueError(f"bounds: {self.model.name} has {self.model.K} parameters, got {len(given)} bounds")
        bounds = []
        for name, pair in zip(self.model.param_names, given):
            is_pair = not isinstance(pair, (str, bytes)) and np.ndim(pair) == 1 and len(pair) == 2
            if not (is_pair and all(map(is_number, pair))):
                raise ValueError(f"bounds.{name}: need a (low, high) pair of numbers, got {pair!r}")
            lo, hi = float(pair[0]), float(pair[1])
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ValueError(f"bounds.{name}: need finite low < high, got ({lo}, {hi})")
            bounds.append((lo, hi))
        object.__setattr__(self, "bounds", tuple(bounds))

    def head(self, rows: int) -> Problem:
        """The same problem on the path's first ``rows`` rows only (their observations and
        inputs): the head before an unobserved tail (:mod:`depi.kernels.tail`)."""
        rows = integer("rows", rows, 2, self.m + 1)
        if rows == self.m + 1:
            return self
        obs = Observations(self.obs.y[:rows], self.obs.mask[:rows], self.obs.dt, self.obs.t0)
        return replace(self, obs=obs, inputs=self.inputs[:rows])

    # Shapes and derived tables -------------------------------------------------------
    @property
    def D(self) -> int:
        return self.obs.D

    @property
    def m(self) -> int:
        return self.obs.m

    @property
    def K(self) -> int:
        return self.model.K

    @property
    def dt(self) -> float:
        return self.obs.dt

    @property
    def kind(self) -> int:
        return MEASUREMENTS[self.measurement]

    @cached_property
    def reads(self) -> np.ndarray:
        return self.model.read_table(self.D)

    @cached_property
    def touch(self) -> np.ndarray:
        return self.model.touch_table(self.D)

    @cached_property
    def ntouch(self) -> np.ndarray:
        return (self.touch >= 0).sum(axis=1).astype(np.int64)

    @cached_property
    def observed(self) -> np.ndarray:
        """``(D,) bool``: components observed at least once."""
        return self.obs.mask.any(axis=0)

    @cached_property
    def lo(self) -> np.ndarray:
        return np.array([b[0] for b in self.bounds])

    @cached_property
    def hi(self) -> np.ndarray:
        return np.array([b[1] for b in self.bounds])

    @cached_property
    def y0(self) -> np.ndarray:
        """y with unobserved entries zeroed (kernels read y only where observed)."""
        return np.where(self.obs.mask, self.obs.y, 0.0)

    @cached_property
    def target(self) -> Target:
        """The arrays A0 reads, packed once for the kernels (:class:`depi.kernels.common.Target`)."""
        scalar = isinstance(self.Rf, float)
        return Target(self.y0, self.obs.mask, self.observed, self.reads, self.touch, self.ntouch, self.lo, self.hi,
                      self.Rm_array, self.Rf if scalar else 1.0, np.ones(self.D) if scalar else self.Rf_array,
                      self.inputs, 0.5 * self.dt, int(self.kind), self.band[0])  # fmt: skip

    @cached_property
    def band(self) -> tuple[np.ndarray, int]:
        """(order, w): the components' order within a time row of the mass matrix's band
        and its lower bandwidth (:func:`depi.kernels.banded.band_order`)."""
        return band_order(self.reads)

    @cached_property
    def Rm_array(self) -> np.ndarray:
        """``(D,)`` measurement weight of each component."""
        return np.broadcast_to(np.asarray(self.Rm, dtype=np.float64), (self.D,)).copy()

    @cached_property
    def Rf_array(self) -> np.ndarray:
        """``(D,)`` model-error weight of each component."""
        return np.broadcast_to(np.asarray(self.Rf, dtype=np.float64), (self.D,)).copy()

    # Checks ---------------------------------------------------------------------------
    def check_path(self, path, name: str = "path") -> np.ndarray:
        path = np.ascontiguousarray(path, dtype=np.float64)
        if path.shape != (self.m + 1, self.D):
            raise ValueError(f"{name}: must have shape {(self.m + 1, self.D)}, got {path.shape}")
        if not np.isfinite(path).all():
            raise ValueError(f"{name}: contains non-finite values")
        return path

    def check_params(self, params, name: str = "params") -> np.ndarray:
        params = np.ascontiguousarray(params, dtype=np.float64).reshape(-1)
        if params.shape != (self.K,):
            raise ValueError(f"{name}: must have shape ({self.K},), got {params.shape}")
        for k, pname in enumerate(self.model.param_names):
            if not self.lo[k] <= params[k] <= self.hi[k]:
                raise ValueError(
                    f"{name}.{pname}: value {params[k]} is outside its bounds [{self.lo[k]}, {self.hi[k]}]"
                )
        return params

    # The action -------------------------------------------------------------------------
    def action_parts(self, path, params, beta: float = 1.0) -> tuple[float, float]:
        """(measurement term, model term at beta) of A0."""
        path, params = self.check_path(path), self.check_params(params)
        meas, model = self.model.kernels.action_parts(path, params, self.target)
        return meas, beta * model

    def action(self, path, params, beta: float = 1.0) -> float:
        """A0 with Rf replaced by beta Rf."""
        return sum(self.action_parts(path, params, beta))

    def site_terms(self, path, params) -> np.ndarray:
        """(m+1, D): the terms of A0 that belong to each path value x_a(n), its measurement
        term and its residual g_a(n)'s model term (none at n = m); they add up to A0."""
        path, params = self.check_path(path), self.check_params(params)
        out = np.empty((self.m + 1, self.D))
        self.model.kernels.site_terms(path, params, self.target, out)
        return out

    def gradient(self, path, params, beta: float = 1.0) -> tuple[float, np.ndarray, np.ndarray]:
        """(A0, dA0/dpath ``(m+1, D)``, dA0/dp ``(K,)``) at beta Rf."""
        path, params = self.check_path(path), self.check_params(params)
        gpath = np.empty_like(path)
        gparams = np.empty(self.K)
        target = self.target._replace(Rf=beta * self.target.Rf)
        a0 = self.model.kernels.action_gradient(path, params, target, gpath, gparams)
        return a0, gpath, gparams


def weights(name: str, value, D: int) -> float | tuple[float, ...]:
    """A weight (> 0, finite): one number, or one per component (a sequence of D)."""
    if is_number(value):
        return _finite_positive(name, value)
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__len__"):
        raise ValueError(f"{name}: must be a positive number or a list of {D} (one per component), got {value!r}")
    values = list(np.asarray(value, dtype=object).reshape(-1)) if isinstance(value, np.ndarray) else list(value)
    if len(values) != D:
        raise ValueError(f"{name}: has {len(values)} values, need one per component (D = {D}): {value!r}")
    return tuple(_finite_positive(f"{name}[{i}]", v) for i, v in enumerate(values))


def known_inputs(model: Model, inputs, rows: int) -> np.ndarray:
    """The model's known inputs as ``(rows, U)`` float64, checked finite."""
    U = model.U
    if inputs is None:
        if U:
            raise ValueError(f"inputs: {model.name} needs its known inputs {', '.join(model.input_names)} "
                             f"at the {rows} grid times")  # fmt: skip
        return np.zeros((rows, 0))
    u = np.asarray(inputs)
    if u.dtype.kind not in "iuf":
        raise ValueError(f"inputs: must be real numbers, got an array of dtype {u.dtype}")
    u = np.ascontiguousarray(u, dtype=np.float64)
    if u.ndim == 1 and U == 1:
        u = u[:, None]
    if u.shape != (rows, U):
        raise ValueError(f"inputs: {model.name} needs shape ({rows}, {U}) (times, inputs "
                         f"{', '.join(model.input_names) or 'none'}), got {u.shape}")  # fmt: skip
    bad = ~np.isfinite(u)
    if bad.any():
        n, j = np.argwhere(bad)[0]
        raise ValueError(f"inputs: {model.input_names[j]} at n = {n} is {u[n, j]} (known inputs must be finite)")
    return u


def random_start(problem: Problem, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random path and parameters: each path value drawn independently from a normal
    distribution with the mean and standard deviation of all observations (the paper
    starts from "an arbitrary initial path"), or uniformly within the model's
    ``STATE_RANGES`` where it gives them (components of different scales, e.g. a
    voltage and gating variables in [0, 1]); each parameter uniformly within its bounds."""
    ranges = problem.model.state_ranges
    if ranges is not None:
        lo, hi = np.array([r[0] for r in ranges]), np.array([r[1] for r in ranges])
        return rng.uniform(lo, hi, size=(problem.m + 1, problem.D)), rng.uniform(problem.lo, problem.hi)
    y = problem.obs.y[problem.obs.mask]
    spread = y.std() if y.size > 1 and y.std() > 0 else 1.0
    path = rng.normal(y.mean(), spread, size=(problem.m + 1, problem.D))
    return path, rng.uniform(problem.lo, problem.hi)
