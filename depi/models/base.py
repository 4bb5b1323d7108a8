"""The model interface: what a user writes to add a model, in one file.

A model is a vector field dx/dt = F(x, p, u) on R^D with K fixed parameters p and U
known inputs u(t) (e.g. an injected current; U may be 0). The sampler updates one path
component at a time, so it needs F one component at a time and the sparsity of F:
which components each F_b reads. A model file defines, at module level:

``PARAMETERS = {"f": (0.0, 20.0), ...}``  (required)
    The K parameter names, in order, each with its default bounds (the support of its
    uniform prior; a config's ``model.bounds`` overrides them).
``reads(D) -> (D, R) int64``  (required)
    ``reads[b]`` lists the R components that F_b depends on. If some F_b read fewer than
    R components, pad their rows by repeating one of their components; the derivative
    entries of the padding (below) must then be exactly 0.0, since the gradient adds
    ``dx[r]`` to component ``reads[b, r]`` for every r. The sampler derives from it which
    F_b a change of x_a touches.
``component(x, p, u, b, reads) -> float``  (required)
    F_b(x, p, u); ``x : (D,)``, ``p : (K,)``, ``u : (U,)`` the known inputs at that time
    (float64 arrays). Numba-compilable in nopython mode: depi applies ``numba.njit``
    (:data:`depi._jit.jit`) to a plain function, or takes an ``@njit`` one as it is.
``component_grad(x, p, u, b, reads, dx, dp) -> None``  (required)
    Writes dF_b/dx[reads[b, r]] into ``dx[r]`` (``dx : (R,)``) and dF_b/dp into
    ``dp : (K,)`` (every entry: 0.0 where F_b does not depend on a parameter).
``INPUTS = ("I_inj",)``  (optional, default ``()``)
    The names of the known inputs, in the order of ``u``.
``COMPONENTS``  (optional)
    The names of the D state components: a tuple (then D = its length) or a function
    ``D -> tuple``; default ``x0, x1, ...``. Data files name their columns by these.
``STATE_RANGES = {"V": (-80.0, 40.0), ...}``  (optional)
    A typical range of every component (by component name), from which the random
    starts of the seeding relaxations are drawn uniformly; default: a normal draw with
    the observations' mean and spread for every component.
``MIN_D``, ``MAX_D``  (optional, default 1 and None)
    The state dimensions the model is defined for.
``NAME``  (optional, default the file's stem)

Inputs are known at the grid times t_n; the trapezoidal action uses u(t_n), and the RK4
integrations (twin truth, forecasts) use (u(t_n) + u(t_n+1)) / 2 at the half steps.
:func:`model_from_module` builds the :class:`Model`; shipped models end with
``MODEL = register(model_from_module(sys.modules[__name__]))`` (see
``depi/models/lorenz96.py``), a user's file is loaded by :mod:`depi.models.userfile`.
"""

from __future__ import annotations

import math
import numbers
import sys
import types
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from depi._jit import jit, source_tag, specialise
from depi.kernels import TEMPLATES


@dataclass(frozen=True, eq=False)
class Model:
    """A dynamical model dx/dt = F(x, p, u) for the path integral.

    Attributes
    ----------
    name : str
        Registry key, as used in config files.
    param_names : tuple of str
        Names of the K parameters, e.g. ``("f",)``.
    param_bounds : tuple of (low, high)
        Default bounds of each parameter: the support of its uniform prior.
    reads : callable
        ``reads(D) -> (D, R) int64``, the components each F_b depends on.
    component, component_grad : numba dispatchers
        F_b and its gradient, see the module docstring.
    min_D, max_D : int, int or None
        Smallest (and largest) state dimension the model is defined for.
    input_names : tuple of str
        Names of the U known inputs.
    components : tuple of str, callable or None
        Names of the state components (see :meth:`component_names`).
    module : module
        The file defining the model; its source hash keys the compiled kernels.
    """

    name: str
    param_names: tuple[str, ...]
    param_bounds: tuple[tuple[float, float], ...]
    reads: Callable[[int], np.ndarray]
    component: Callable
    component_grad: Callable
    min_D: int = 1
    module: types.ModuleType | None = field(default=None, repr=False)
    max_D: int | None = None
    input_names: tuple[str, ...] = ()
    components: tuple[str, ...] | Callable[[int], tuple[str, ...]] | None = None
    state_ranges: tuple[tuple[float, float], ...] | None = None

    @property
    def K(self) -> int:
        """Number of parameters."""
        return len(self.param_names)

    @property
    def U(self) -> int:
        """Number of known inputs."""
        return len(self.input_names)

    def component_names(self, D: int) -> tuple[str, ...]:
        """The names of the D state components (``x0, x1, ...`` unless the model names them)."""
        self.check_D(D)
        if self.components is None:
            return tuple(f"x{a}" for a in range(D))
        names = tuple(self.components(D)) if callable(self.components) else tuple(self.components)
        if len(names) != D or not all(isinstance(n, str) and n for n in names) or len(set(names)) != D:
            raise ValueError(f"COMPONENTS: {self.name} must name its {D} components with distinct non-empty "
                             f"strings, got {names!r}")  # fmt: skip
        return names

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name: must be a non-empty string, got {self.name!r}")
        names = tuple(self.param_names)
        if not all(isinstance(n, str) and n for n in names) or len(set(names)) != len(names):
            raise ValueError(f"param_names: must be distinct non-empty strings, got {self.param_names!r}")
        bounds = tuple(self.param_bounds)
        if len(bounds) != len(names):
            raise ValueError(f"param_bounds: {self.name} has {len(names)} parameters, "
                             f"got {len(bounds)} bounds")  # fmt: skip
        for n, pair in zip(names, bounds):
            pair = tuple(pair) if np.ndim(pair) == 1 else (pair,)
            finite = all(_is_number(v) and math.isfinite(v) for v in pair)
            if not (len(pair) == 2 and finite and pair[0] < pair[1]):
                raise ValueError(f"param_bounds.{n}: need finite low < high, got {pair!r}")
        if not (_is_number(self.min_D) and isinstance(self.min_D, (int, np.integer)) and self.min_D >= 1):
            raise ValueError(f"MIN_D: must be an integer >= 1, got {self.min_D!r}")
        if self.max_D is not None and not (isinstance(self.max_D, (int, np.integer)) and not isinstance(
                self.max_D, bool) and self.max_D >= self.min_D):  # fmt: skip
            raise ValueError(f"MAX_D: must be None or an integer >= MIN_D = {self.min_D}, got {self.max_D!r}")
        inputs = self.input_names
        if isinstance(inputs, str) or not all(isinstance(n, str) and n.isidentifier() for n in inputs) or len(
                set(inputs)) != len(tuple(inputs)):  # fmt: skip
            raise ValueError(f"INPUTS: must be distinct names (identifiers), got {inputs!r}")
        object.__setattr__(self, "input_names", tuple(inputs))
        if isinstance(self.components, (tuple, list)):
            object.__setattr__(self, "components", tuple(self.components))
            if self.max_D is None and self.min_D == 1:
                object.__setattr__(self, "min_D", len(self.components))
                object.__setattr__(self, "max_D", len(self.components))

    def check_D(self, D: int) -> None:
        """Raise ``ValueError`` if the model is not defined for state dimension D."""
        if not _is_number(D) or not (isinstance(D, (int, np.integer)) or (math.isfinite(D) and float(D).is_integer())):
            raise ValueError(f"D: {self.name} needs an integer D >= {self.min_D}, got {D!r}")
        if D < self.min_D or (self.max_D is not None and D > self.max_D):
            need = f"D = {self.min_D}" if self.max_D == self.min_D else (
                f"D >= {self.min_D}" + (f" and <= {self.max_D}" if self.max_D is not None else ""))  # fmt: skip
            raise ValueError(f"D: {self.name} needs {need}, got {D!r}")

    def read_table(self, D: int) -> np.ndarray:
        """``reads(D)`` checked: (D, R) int64 with entries in [0, D)."""
        self.check_D(D)
        table = np.ascontiguousarray(self.reads(D), dtype=np.int64)
        if table.ndim != 2 or table.shape[0] != D:
            raise ValueError(f"reads: {self.name}.reads({D}) must have shape ({D}, R), got {table.shape}")
        if table.min() < 0 or table.max() >= D:
            raise ValueError(f"reads: {self.name}.reads({D}) has entries outside [0, {D})")
        return table

    def touch_table(self, D: int) -> np.ndarray:
        """``touch[a]``: the components b whose g_b involves x_a, padded with -1.

        g_b(n) = x_b(n+1) - x_b(n) - dt/2 [F_b(x(n+1)) + F_b(x(n))] involves x_a when
        b == a or when F_b reads x_a.
        """
        table = self.read_table(D)
        touched = [{a} for a in range(D)]
        for b in range(D):
            for a in table[b]:
                touched[int(a)].add(b)
        width = max(len(s) for s in touched)
        out = np.full((D, width), -1, dtype=np.int64)
        for a, s in enumerate(touched):
            out[a, : len(s)] = sorted(s)
        return out

    @cached_property
    def kernels(self) -> types.SimpleNamespace:
        """The action, sampler and integrator kernels compiled for this model."""
        module = self.module or sys.modules[self.component.py_func.__module__]
        bindings = {
            "component": self.component,
            "component_grad": self.component_grad,
        }
        return specialise(TEMPLATES, bindings, source_tag(self.name, module))


REQUIRED = ("PARAMETERS", "reads", "component", "component_grad")


def model_from_module(module: types.ModuleType, name: str | None = None) -> Model:
    """The :class:`Model` a model file defines (the names in this module's docstring);
    ``name`` overrides its ``NAME``.

    ``ValueError`` naming the file and the missing or malformed name."""
    where = getattr(module, "__file__", None) or module.__name__
    missing = [n for n in REQUIRED if not hasattr(module, n)]
    if missing:
        raise ValueError(f"{where}: the model file lacks {', '.join(missing)} (a model file defines "
                         f"{', '.join(REQUIRED)}; see depi.models.base)")  # fmt: skip
    params = module.PARAMETERS
    if not isinstance(params, dict) or not params:
        raise ValueError(f"{where}: PARAMETERS must be a non-empty mapping of parameter names to (low, high) "
                         f"default bounds, got {params!r}")  # fmt: skip
    funcs = {}
    for fname in ("reads", "component", "component_grad"):
        f = getattr(module, fname)
        if not callable(f):
            raise ValueError(f"{where}: {fname} must be a function, got {f!r}")
        funcs[fname] = f
    for fname in ("component", "component_grad"):
        if not hasattr(funcs[fname], "py_func"):  # not yet a Numba dispatcher
            funcs[fname] = jit(funcs[fname])
    components = getattr(module, "COMPONENTS", None)
    ranges = getattr(module, "STATE_RANGES", None)
    if ranges is not None:
        names = tuple(components) if isinstance(components, (tuple, list)) else None
        if not isinstance(ranges, dict) or names is None or set(ranges) != set(names):
            raise ValueError(f"{where}: STATE_RANGES must map every name of a fixed COMPONENTS tuple to a "
                             f"(low, high) range, got {ranges!r}")  # fmt: skip
        for n in names:
            r = ranges[n]
            if not (np.ndim(r) == 1 and len(r) == 2 and all(_is_number(v) and math.isfinite(v) for v in r)
                    and r[0] < r[1]):  # fmt: skip
                raise ValueError(f"{where}: STATE_RANGES.{n}: need finite low < high, got {r!r}")
        ranges = tuple((float(ranges[n][0]), float(ranges[n][1])) for n in names)
    try:
        return Model(
            name=name or getattr(module, "NAME", None) or Path(where).stem,
            param_names=tuple(params),
            param_bounds=tuple(tuple(b) if np.ndim(b) == 1 else b for b in params.values()),
            reads=funcs["reads"],
            component=funcs["component"],
            component_grad=funcs["component_grad"],
            min_D=getattr(module, "MIN_D", 1),
            max_D=getattr(module, "MAX_D", None),
            input_names=tuple(getattr(module, "INPUTS", ())),
            components=components,
            state_ranges=ranges,
            module=module,
        )
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


_REGISTRY: dict[str, Model] = {}


def register(model: Model) -> Model:
    """Add a model to the registry under ``model.name`` and return it."""
    if not isinstance(model, Model):
        raise ValueError(f"model: must be a depi.models.Model, got {model!r}")
    _REGISTRY[model.name] = model
    return model
