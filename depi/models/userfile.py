"""A user's own model file: imported once per content, checked, made a :class:`Model`.

``model: {file: path/to/my_model.py, D: ...}`` in a config names a Python file that
defines the names listed in :mod:`depi.models.base` (nothing in depi or the schema is
edited). The file is imported under a module name carrying a hash of its content, so an
edited file is another module, another model fingerprint (resumed chains refuse it) and
another set of compiled kernels; an unchanged file is imported once per process.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from pathlib import Path

import numpy as np

from depi.models.base import Model, model_from_module

_LOADED: dict[tuple[str, str], Model] = {}


def load_model_file(path: str) -> Model:
    """The model defined by the file at ``path`` (relative to the working directory).

    ``ValueError`` naming the file if it is missing, does not import, or lacks or
    misdefines one of the required names."""
    p = Path(path)
    if p.suffix != ".py":
        raise ValueError(f"{path}: a model file is a Python file ending in .py")
    try:
        source = p.read_bytes()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the model file ({exc.strerror or exc})") from None
    digest = hashlib.sha256(source).hexdigest()
    key = (str(p.resolve()), digest)
    if key in _LOADED:
        return _LOADED[key]
    name = f"depi_user_model_{''.join(c if c.isalnum() else '_' for c in p.stem)}_{digest[:12]}"
    spec = importlib.util.spec_from_file_location(name, p)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        line = f" (line {exc.lineno})" if isinstance(exc, SyntaxError) and exc.lineno else ""
        raise ValueError(f"{path}: the model file does not import: {type(exc).__name__}: {exc}{line}") from None
    model = model_from_module(module, name=getattr(module, "NAME", None) or p.stem)
    _LOADED[key] = model
    return model


def check_model(model: Model, D: int) -> None:
    """Evaluate a model once at dimension D, before any sampling: its ``reads`` table,
    and ``component`` and ``component_grad`` compiled and called at a point within the
    parameter bounds. ``ValueError`` naming the file and what failed."""
    where = getattr(model.module, "__file__", model.name)
    try:
        reads = model.read_table(D)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    except Exception as exc:
        raise ValueError(f"{where}: reads({D}) failed: {type(exc).__name__}: {exc}") from None
    x = np.linspace(0.1, 0.9, D)
    p = np.array([0.5 * (lo + hi) for lo, hi in model.param_bounds])
    u = np.zeros(model.U)
    dx = np.zeros(reads.shape[1])
    dp = np.zeros(model.K)
    for fname in ("component", "component_grad"):
        f = getattr(model, fname)
        try:
            for b in range(D):
                value = f(x, p, u, b, reads) if fname == "component" else f(x, p, u, b, reads, dx, dp)
                if fname == "component" and not isinstance(value, (float, np.floating)):
                    raise TypeError(f"returned {value!r}, not a float")
                if fname == "component_grad":
                    for r in range(reads.shape[1]):
                        if reads[b, r] in reads[b, :r] and dx[r] != 0.0:
                            raise ValueError(f"row {b} of reads repeats component {reads[b, r]} at entry {r} "
                                             f"(padding), but dx[{r}] = {dx[r]}: padded entries must be 0.0")  # fmt: skip
        except ValueError as exc:
            raise ValueError(f"{where}: {fname}: {exc}") from None
        except Exception as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            raise ValueError(f"{where}: {fname}(x, p, u, b, reads{', dx, dp' if fname != 'component' else ''}) "
                             f"fails at D = {D}: {type(exc).__name__}: {first}") from None  # fmt: skip
