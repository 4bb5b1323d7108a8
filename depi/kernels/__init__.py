"""Jitted kernels on plain arrays, and the registry of transition kernels.

A transition kernel is one module (``metropolis``, ``hmc``, ``mala``, ``blocks``) exposing ``NAME``;
``TEMPLATES``, its template functions (compiled per model by
:func:`depi._jit.specialise`, reached as ``model.kernels``); ``State``, its own part of
the chain state (a NamedTuple of arrays) with ``DIMS``, their dimension names in a
checkpoint; ``init(problem, settings)`` (called before the seeding: a ValueError there
refuses the problem at once); ``schedule(settings, phase)``, the phase's
:class:`~depi.kernels.common.Schedule` with its adaptation settings; ``run(...)``, one
phase's sweeps recorded by :func:`depi.kernels.record.record_step`; ``PRECONDITIONED``
(whether it needs the Gauss-Newton mass matrix at its phase's start) and, if so,
``preconditioned_rows(target)`` (the path rows that matrix covers: HMC leaves out an
unobserved tail, which it samples in model-error coordinates, :mod:`depi.kernels.tail`);
``tuning(settings, state)``, what the summary's kernel checks read (initial and adapted
step, acceptance target, energy sums: :func:`depi.diagnostics.kernel_warnings`);
``describe(settings)``, the kernel and its settings in a sentence (the report's front
page, :mod:`depi.frontpage`); and ``NS_PER_SITE_STEP`` (the cluster runtime estimate). A
preconditioned kernel also says in ``MASS_MATRIX`` what the sampler builds when its phase
starts: ``"factor"``, the HMC mass matrix's factor (:func:`depi.burnin.preconditioner`,
remade from the warm-up's sums by :func:`depi.burnin.averaged_preconditioner`), or
``"hessian"``, the Gauss-Newton Hessian itself (:func:`depi.burnin.hessian_preconditioner`,
:func:`depi.burnin.averaged_hessian`), which ``blocks`` factors block by block. Adding a
kernel is its module and one line in :data:`KERNELS`.
"""

from depi.kernels import action, blocks, hmc, laplace, mala, metropolis, record, rk4, tail

#: The transition kernels by name (``sampler.kernel`` in the config).
KERNELS = {k.NAME: k for k in (metropolis, hmc, mala, blocks)}

TEMPLATES = (
    (action, ("fill_cache", "measurement_total", "model_total", "action_parts", "action_gradient",
                "measurement_gradient", "model_gradient_row", "gradient_into", "site_terms")),
    (record, ("count_whole_move", "record_energy", "record_step")),
    (tail, tail.TEMPLATES),
    (laplace, laplace.TEMPLATES),
    *((k, k.TEMPLATES) for k in KERNELS.values()),
    (rk4, ("vector_field", "rk4_trajectory", "rk4_ensemble")),
)
