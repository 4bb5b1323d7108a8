"""The one place for Numba compilation flags, and per-model kernel specialisation.

Kernels that call a model's vector field are written once, as plain Python functions in
the template modules of :mod:`depi.kernels`, and refer to the model's functions by the
global names ``component``, ``component_grad`` and ``NPARAMS``. :func:`specialise`
compiles a copy of every template for one model, with those globals bound to the model's
jitted functions, so the model's code is inlined into the sampler (no indirect calls).

Numba's on-disk cache keys a function by its file and qualified name, not by the
globals it reads, so each copy is given a qualified name carrying the model's name and
a hash of the model's source file and of depi's kernel sources: a second process finds the
compiled kernels in the cache, and editing a model file or a kernel module compiles fresh
kernels instead of reusing stale ones (Numba itself checks only each function's own file).
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import types
from collections.abc import Iterable, Mapping
from pathlib import Path

import numba

#: Flags for every jitted function in depi. ``fastmath`` stays off so that results do
#: not depend on instruction reordering (chunked runs must be bit-identical).
JIT_OPTIONS = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}

jit = numba.njit(**JIT_OPTIONS)


def inline(func):
    """Mark a template function to be inlined into its callers at Numba-IR level.

    For small hot helpers that take many arrays: as a separate call each array argument
    costs an unpacked struct, which made the sweep four times slower.
    """
    func._depi_inline = True
    return func


def source_tag(name: str, module: types.ModuleType) -> str:
    """A cache tag for a model's kernels: its name and a short hash of its module's source
    and of depi's kernel sources (:func:`kernel_sources_digest`)."""
    try:
        source = inspect.getsource(module)
    except (OSError, TypeError):
        source = repr(sorted(vars(module)))
    digest = hashlib.sha256(source.encode() + kernel_sources_digest()).hexdigest()[:12]
    return f"{name}_{digest}"


@functools.cache
def kernel_sources_digest() -> bytes:
    """A hash of every module the specialised kernels are compiled from or call
    (``depi/kernels/*.py``, ``depi/moments.py``, this file). Numba's cache checks only
    the file a function is defined in, so a kernel whose callees changed in another file
    (inlined templates, plain jitted helpers) would load its stale compiled copy: with
    this hash in the tag, any edit to them compiles every model's kernels afresh."""
    h = hashlib.sha256()
    for path in kernel_source_files():
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    return h.digest()


def kernel_source_files() -> list[Path]:
    """The files :func:`kernel_sources_digest` hashes, sorted."""
    root = Path(__file__).resolve().parent
    return sorted([*(root / "kernels").glob("*.py"), root / "moments.py", Path(__file__).resolve()])


def specialise(
    templates: Iterable[tuple[types.ModuleType, tuple[str, ...]]],
    bindings: Mapping[str, object],
    tag: str,
) -> types.SimpleNamespace:
    """Compile copies of template functions with model-specific globals.

    Parameters
    ----------
    templates : iterable of (module, names)
        Template modules and the names of the plain-Python functions to compile from each.
    bindings : mapping
        Globals to bind in every copy (the model's jitted functions and constants).
    tag : str
        Appended to each function's qualified name; must identify the bindings.

    Returns
    -------
    types.SimpleNamespace
        One jitted dispatcher per template name. Copies call each other, so a template
        calling another template reaches the specialised copy.
    """
    namespaces = []
    compiled = {}
    for module, names in templates:
        namespace = dict(vars(module))
        namespace.update(bindings)
        namespaces.append(namespace)
        for name in names:
            original = getattr(module, name)
            copy = types.FunctionType(original.__code__, namespace, name, original.__defaults__)
            copy.__qualname__ = f"{name}__{tag}"
            options = dict(JIT_OPTIONS, inline="always") if getattr(original, "_depi_inline", False) else JIT_OPTIONS
            compiled[name] = numba.njit(**options)(copy)
    # Compilation is lazy, so binding the copies now lets templates reach each other's
    # specialised copies, across template modules too.
    for namespace in namespaces:
        namespace.update(compiled)
    return types.SimpleNamespace(**compiled)
