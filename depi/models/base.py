"""The model interface: what a user writes to add a model, in one file.

A model is a vector field dx/dt = F(x, p) on R^D with K fixed parameters p. The sampler
updates one path component at a time, so it needs F one component at a time and the
sparsity of F: which components each F_b reads. A model file provides

``reads(D) -> (D, R) int64``
    ``reads[b]`` lists the R components that F_b depends on (pad with repeats if some
    F_b read fewer). The sampler derives from it which F_b a change of x_a touches.
``component(x, p, b, reads) -> float``
    F_b(x, p), Numba-compilable (``@depi._jit.jit``); ``x : (D,)``, ``p : (K,)``.
``component_grad(x, p, b, reads, dx, dp) -> None``
    Writes dF_b/dx[reads[b, r]] into ``dx[r]`` (``dx : (R,)``) and dF_b/dp into
    ``dp : (K,)``. Needed for the exact action gradient (Langevin relaxation).

and registers a :class:`Model` with :func:`register`. See ``depi/models/lorenz96.py``.
"""

from __future__ import annotations

import math
import numbers
import sys
import types
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from depi._jit import source_tag, specialise
from depi.kernels import TEMPLATES


@dataclass(frozen=True, eq=False)
class Model:
    """A dynamical model dx/dt = F(x, p) for the path integral.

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
    min_D : int
        Smallest state dimension the model is defined for.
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

    @property
    def K(self) -> int:
        """Number of parameters."""
        return len(self.param_names)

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
            raise ValueError(f"min_D: must be an integer >= 1, got {self.min_D!r}")

    def check_D(self, D: int) -> None:
        """Raise ``ValueError`` if the model is not defined for state dimension D."""
        if not _is_number(D) or not (isinstance(D, (int, np.integer)) or (math.isfinite(D) and float(D).is_integer())):
            raise ValueError(f"D: {self.name} needs an integer D >= {self.min_D}, got {D!r}")
        if D < self.min_D:
            raise ValueError(f"D: {self.name} needs D >= {self.min_D}, got {D!r}")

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


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


_REGISTRY: dict[str, Model] = {}


def register(model: Model) -> Model:
    """Add a model to the registry under ``model.name`` and return it."""
    if not isinstance(model, Model):
        raise ValueError(f"model: must be a depi.models.Model, got {model!r}")
    _REGISTRY[model.name] = model
    return model
