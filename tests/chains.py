"""The statistical tests' shared helpers: independent chains of a problem run in process,
and the Monte Carlo standard error of their means."""

import arviz as az
import numpy as np

from depi.models import get_model
from depi.moments import merge_all
from depi.problem import Observations, Problem
from depi.sampler import init_state, sample


def linear_problem(bounds=None):
    """The linear model's exactly Gaussian posterior (tests/naive.py solves it): D = 4,
    m = 10, every component observed at even n, Rm = Rf = 4; ``bounds`` on its parameter p."""
    D, m = 4, 10
    rng = np.random.default_rng(11)
    mask = np.zeros((m + 1, D), bool)
    mask[::2, :] = True
    y = rng.normal(1.0, 1.0, size=(m + 1, D))
    return Problem(get_model("linear"), Observations(np.where(mask, y, np.nan), mask, 0.3), Rm=4.0, Rf=4.0,
                   measurement="gaussian", bounds=bounds)  # fmt: skip


def run_chains(problem, cfg, seeds, record, states=None):
    """One chain per seed, its burn-in then ``record`` recorded sweeps or transitions:
    (the chains' running moments merged, draws ``(chain, draw, values + parameters)``);
    the chains' final states appended to ``states`` if given."""
    states, draws = [] if states is None else states, []
    for seed in seeds:
        state = init_state(problem, cfg, seed)
        trace = sample(problem, cfg, state, cfg.burnin_sweeps + record)
        states.append(state)
        draws.append(np.concatenate([trace.samples_path.reshape(len(trace.sample_sweep), -1),
                                     trace.samples_params], axis=1))  # fmt: skip
    return merge_all([s.moments for s in states]), np.stack(draws)


def mcse(series):
    """MCSE of the mean of each column of ``series : (chain, draw, S)`` (arviz)."""
    return az.mcse(az.convert_to_dataset(series), method="mean")["x"].values


def mean_z(moments, draws, mean):
    """Each value's sampled mean against the exact ``mean``, in Monte Carlo standard errors."""
    return (moments.mean - mean) / mcse(draws)


def rms_z(moments, draws, mean, sd):
    """Each value's sampled RMS against the exact ``sd``, in Monte Carlo standard errors
    (through the standard deviation's influence function ((x - mu)^2 - sd^2) / (2 sd))."""
    return (moments.rms - sd) / mcse(((draws - mean) ** 2 - sd**2) / (2 * sd))
