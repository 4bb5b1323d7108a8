"""Jitted kernels on plain arrays. The templates here call the model's F_b and are
compiled per model by :func:`depi._jit.specialise` (reached as ``model.kernels``)."""

from depi.kernels import action, hmc, metropolis, rk4

TEMPLATES = (
    (action, ("fill_cache", "measurement_total", "model_total", "action_parts", "action_gradient",
                "gradient_into")),
    (hmc, ("gauss_newton", "energy_gradient", "run_hmc")),
    (metropolis, ("site_commit", "param_delta", "run_sweeps")),
    (rk4, ("vector_field", "rk4_trajectory", "rk4_ensemble")),
)
