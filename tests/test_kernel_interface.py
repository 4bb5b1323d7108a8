"""The kernel interface: every registered kernel exposes it, and no jitted function takes
a long argument list (the problem, schedule, state and recorder travel packed)."""

import inspect

import numba

from depi import _jit
from depi.kernels import KERNELS, TEMPLATES, banded, common
from depi.moments import accumulate
from depi.sampler import MASS_MATRICES

MAX_ARGS = 12


def test_every_kernel_is_registered_with_its_interface():
    for name, k in KERNELS.items():
        assert k.NAME == name and isinstance(k.PRECONDITIONED, bool) and k.NS_PER_SITE_STEP > 0
        assert set(k.DIMS) == set(k.State._fields), name
        assert all(callable(getattr(k, f)) for f in ("init", "schedule", "run", "tuning", "describe",
                                                     "transition_seconds")), name
        assert not k.PRECONDITIONED or callable(k.preconditioned_rows), name
        assert not k.PRECONDITIONED or k.MASS_MATRIX in MASS_MATRICES, name  # what the sampler builds for it


def test_no_jitted_function_takes_more_than_12_arguments():
    functions = {f"{m.__name__}.{n}": getattr(m, n) for m, names in TEMPLATES for n in names}
    for module in (banded, common):
        functions |= {f"{module.__name__}.{n}": f.py_func for n, f in vars(module).items()
                      if isinstance(f, numba.core.registry.CPUDispatcher)}  # fmt: skip
    functions["depi.moments.accumulate"] = accumulate.py_func
    assert len(functions) > 25 and "depi.kernels.hmc.hmc_run" in functions
    counts = {name: len(inspect.signature(f).parameters) for name, f in functions.items()}
    assert max(counts.values()) <= MAX_ARGS, sorted(counts.items(), key=lambda kv: -kv[1])[:5]
    assert _jit.JIT_OPTIONS["fastmath"] is False  # bit-identical chunked runs rely on it
