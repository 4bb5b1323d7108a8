"""The MALA kernel is HMC with one leapfrog step, under its own name and state."""

import numpy as np
from conftest import random_problem

from depi.sampler import SamplerSettings, init_state, sample


def test_mala_is_hmc_with_one_leapfrog_step():
    problem = random_problem("lorenz96", 8, 12, 3)
    # The paper's burn-in (the seeding relaxations' tempered transitions are HMC's, with
    # hmc_leapfrog steps, whatever the kernel), then the gradient kernel's warm-up.
    common = dict(burnin="paper", anneal_sweeps=60, settle_sweeps=40, hmc_warmup=100, thin=3, trace_stride=7)
    runs = {}
    for kernel, leapfrog in (("mala", 8), ("hmc", 1)):  # MALA ignores hmc_leapfrog
        cfg = SamplerSettings(kernel=kernel, hmc_leapfrog=leapfrog, **common)
        state = init_state(problem, cfg, 7)
        runs[kernel] = state, sample(problem, cfg, state, 400)
    (mala, t_mala), (hmc, t_hmc) = runs["mala"], runs["hmc"]
    assert list(mala.kernels) == ["metropolis", "mala"] and list(hmc.kernels) == ["metropolis", "hmc"]
    for name in vars(t_hmc):
        np.testing.assert_array_equal(getattr(t_mala, name), getattr(t_hmc, name), err_msg=name)
    for name, value in hmc.kernels["hmc"]._asdict().items():
        np.testing.assert_array_equal(getattr(mala.kernels["mala"], name), value, err_msg=name)
    # It moves, and not always: a real Metropolis-Hastings test.
    assert 0.3 < np.nanmean(t_mala.accept[t_mala.trace_sweep >= 200]) < 0.99
