"""The instruction sets numpy's and OpenBLAS's kernels are held to in the tests and in
their subprocesses (the workflow runs): x86-64-v3 (AVX2, FMA).

Both libraries pick their kernels by the CPU at run time, and on AVX-512 both round
differently in the last bit (numpy's vectorised ``**``; the BLAS under the seeding's
linear algebra and scipy's relaxations), so the pinned outputs (tests/data/reference.json,
recorded on AVX2) would depend on the machine that runs the suite: measured on an
AVX-512 machine, 53 differences on the landscape config alone, none with these set.
:func:`pin` sets them where unset; it must run before numpy is imported."""

import os

PINNED_KERNELS = {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR", "OPENBLAS_CORETYPE": "Haswell"}


def pin() -> None:
    """Set :data:`PINNED_KERNELS` in the environment, keeping a value already there."""
    for name, value in PINNED_KERNELS.items():
        os.environ.setdefault(name, value)
