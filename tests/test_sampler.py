"""The Metropolis kernel against a reference that recomputes the whole action per move."""

import naive
import numpy as np
import pytest
from conftest import random_problem
from hypothesis import given, settings
from hypothesis import strategies as st

from depi.moments import Moments
from depi.sampler import SamplerSettings, init_state, sample


@settings(max_examples=25, deadline=None)
@given(
    model=st.sampled_from(["lorenz96", "linear"]),
    D=st.integers(4, 7),
    m=st.integers(1, 5),
    seed=st.integers(0, 2**32 - 1),
    measurement=st.sampled_from(["gaussian", "lorentzian"]),
    weighted=st.booleans(),
)
def test_local_action_changes_decide_like_full_action_differences(model, D, m, seed, measurement, weighted):
    """Each move's local dA (8 model terms and one measurement term for Lorenz96) must
    equal the full-action difference: replaying the same random draws with full-action
    differences must accept and reject the same moves, through annealing, adaptation and
    recording."""
    # weighted: per-component Rm and Rf (the kernel's general branch; scalar weights take
    # the one without the per-component multiply).
    rng = np.random.default_rng(seed)
    weights = ({"Rm": tuple(rng.uniform(2.0, 12.0, D)), "Rf": tuple(rng.uniform(5.0, 40.0, D))} if weighted
               else {"Rf": 20.0})  # fmt: skip
    problem = random_problem(model, D, m, seed, measurement, **weights)
    cfg = SamplerSettings(beta0=0.05, anneal_sweeps=6, settle_sweeps=3, adapt_every=2, thin=1, end_stride=1,
                          trace_stride=1, initial_step=0.7)  # fmt: skip
    state = init_state(problem, cfg, seed)
    start = state.copy()
    sample(problem, cfg, state, 14)
    path, params, recorded = naive.replay_sweeps(naive.VECTOR_FIELDS[model], problem, cfg, start, 14)
    np.testing.assert_allclose(state.path, path, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(state.params, params, rtol=1e-12, atol=1e-12)
    assert state.moments.count == len(recorded) == 5
    ref = Moments.of_samples(recorded)
    np.testing.assert_allclose(state.moments.mean, ref.mean, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(state.moments.m2, ref.m2, rtol=1e-9, atol=1e-10)


def test_caches_stay_exact_and_trace_matches_full_action():
    problem = random_problem("lorenz96", 8, 10, 7, Rf=50.0)
    cfg = SamplerSettings(anneal_sweeps=50, settle_sweeps=20, trace_stride=10, thin=5, end_stride=3)
    state = init_state(problem, cfg, 1)
    trace = sample(problem, cfg, state, 120)
    assert trace.trace_sweep.tolist() == list(range(9, 120, 10))
    meas, model = problem.action_parts(state.path, state.params)
    assert trace.action_meas[-1] == pytest.approx(meas, rel=1e-12)
    assert trace.action_model[-1] == pytest.approx(model, rel=1e-9)
    assert trace.beta[0] == pytest.approx(cfg.beta(9)) and trace.beta[-1] == 1.0
    np.testing.assert_array_equal(trace.sample_sweep, np.arange(70, 120, 5))
    np.testing.assert_array_equal(trace.end_sweep, np.arange(70, 120, 3))
    # Every component is observed somewhere in this random mask: no unobserved class.
    assert problem.observed.all() and np.isnan(trace.accept[:, 1]).all()
    assert ((trace.accept[:, [0, 2]] >= 0) & (trace.accept[:, [0, 2]] <= 1)).all()
    assert state.moments.count == 50


def test_step_sizes_adapt_in_burnin_only():
    problem = random_problem("lorenz96", 6, 6, 2)
    cfg = SamplerSettings(anneal_sweeps=200, settle_sweeps=100, adapt_every=20, initial_step=5.0)
    state = init_state(problem, cfg, 3)
    sample(problem, cfg, state, 300)
    ms = state.kernels["metropolis"]
    frozen = ms.step_path.copy(), ms.step_params.copy()
    assert not np.allclose(frozen[0], 5.0)
    sample(problem, cfg, state, 200)
    np.testing.assert_array_equal(ms.step_path, frozen[0])
    np.testing.assert_array_equal(ms.step_params, frozen[1])


def test_beta_schedule_is_geometric():
    cfg = SamplerSettings(beta0=0.01, anneal_sweeps=200_000)
    betas = np.array([cfg.beta(s) for s in range(0, 200_000, 1000)])
    assert cfg.beta(0) == pytest.approx(0.01) and cfg.beta(199_999) == 1.0 and cfg.beta(250_000) == 1.0
    ratios = betas[1:] / betas[:-1]
    np.testing.assert_allclose(ratios, ratios[0], rtol=1e-9)


def test_a_chain_started_at_a_given_point_is_the_seeds_fresh_chain_there(monkeypatch):
    """``init_state(..., start=(path, params))``: the chain starts at copies of the point
    with the seed's untouched generator and each kernel's initial state (the state the
    benchmarks used to build by hand), and runs no seeding relaxation even with
    ``burnin: relax``; a start of the wrong shape is refused with both shapes named."""
    import depi.sampler
    from depi.kernels import KERNELS

    problem = random_problem("lorenz96", 6, 8, 3, Rf=50.0)
    cfg = SamplerSettings(kernel="hmc", burnin="relax", hmc_warmup=4, thin=1, end_stride=1, trace_stride=1)
    rng = np.random.default_rng(5)
    path, params = rng.normal(0.0, 3.0, (9, 6)), np.array([8.0])

    def no_relaxation(*args, **kwargs):
        raise AssertionError("init_state relaxed although a start was given")

    monkeypatch.setattr(depi.sampler, "seed_by_relaxation", no_relaxation)
    state = init_state(problem, cfg, 11, start=(path, params))
    fresh = np.random.Generator(np.random.PCG64(11))
    assert state.rng_state == fresh.bit_generator.state
    np.testing.assert_array_equal(state.path, path)
    np.testing.assert_array_equal(state.params, params)
    assert state.path is not path and state.params is not params
    assert state.sweep == 0 and state.relax_actions.size == 0 and state.moments.count == 0
    assert state.moments.mean.shape == (9 * 6 + 1,)
    assert list(state.kernels) == ["hmc"]
    assert type(state.kernels["hmc"]) is type(KERNELS["hmc"].init(problem, cfg))
    # Two chains from the same point and seed run the same bits.
    other = init_state(problem, cfg, 11, start=(path, params))
    sample(problem, cfg, state, 8)
    sample(problem, cfg, other, 8)
    np.testing.assert_array_equal(state.path, other.path)
    assert not np.array_equal(state.path, path)  # and they moved
    with pytest.raises(ValueError, match=r"start has shapes \(9, 5\), \(1,\); the problem's are \(9, 6\), \(1,\)"):
        init_state(problem, cfg, 11, start=(path[:, :5], params))
