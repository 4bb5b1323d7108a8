"""The action and its gradient against the NumPy reference, finite differences and a
hand computation."""

import naive
import numpy as np
import pytest
from conftest import random_problem
from hypothesis import given, settings
from hypothesis import strategies as st

from depi.models import get_model
from depi.problem import Observations, Problem


@settings(max_examples=40, deadline=None)
@given(
    model=st.sampled_from(["lorenz96", "linear"]),
    D=st.integers(4, 9),
    m=st.integers(1, 7),
    seed=st.integers(0, 2**32 - 1),
    measurement=st.sampled_from(["gaussian", "lorentzian"]),
    beta=st.floats(0.01, 1.0),
    weighted=st.booleans(),
)
def test_action_matches_reference(model, D, m, seed, measurement, beta, weighted):
    weights = per_component_weights(D, seed) if weighted else {}
    problem = random_problem(model, D, m, seed, measurement, **weights)
    rng = np.random.default_rng(seed + 1)
    path = rng.normal(0, 2, size=(m + 1, D))
    params = rng.uniform(problem.lo, problem.hi)
    F = naive.VECTOR_FIELDS[model]
    y = np.where(problem.obs.mask, problem.obs.y, 0.0)
    expected = naive.action(F, path, params, y, problem.obs.mask, problem.Rm_array, problem.Rf_array, problem.dt,
                            measurement, beta)  # fmt: skip
    assert problem.action(path, params, beta) == pytest.approx(expected, rel=1e-12)


def per_component_weights(D, seed):
    """Unequal Rm and Rf, one per component (spanning two decades)."""
    rng = np.random.default_rng(seed + 7)
    return {"Rm": tuple(10 ** rng.uniform(-1, 1, D)), "Rf": tuple(10 ** rng.uniform(0, 2, D))}


@pytest.mark.parametrize("weighted", [False, True], ids=["scalar", "per-component"])
@pytest.mark.parametrize("model", ["lorenz96", "linear"])
@pytest.mark.parametrize("measurement", ["gaussian", "lorentzian"])
def test_gradient_matches_finite_differences(model, measurement, weighted):
    problem = random_problem(model, 6, 5, 3, measurement, **(per_component_weights(6, 3) if weighted else {}))
    rng = np.random.default_rng(4)
    path = rng.normal(0, 2, size=(6, 6))
    params = rng.uniform(problem.lo, problem.hi) * 0.5
    beta = 0.3
    a0, gpath, gparams = problem.gradient(path, params, beta)
    assert a0 == pytest.approx(problem.action(path, params, beta), rel=1e-12)
    h = 1e-6
    fd = np.empty_like(path)
    for idx in np.ndindex(path.shape):
        up, down = path.copy(), path.copy()
        up[idx] += h
        down[idx] -= h
        fd[idx] = (problem.action(up, params, beta) - problem.action(down, params, beta)) / (2 * h)
    fdp = np.empty_like(params)
    for k in range(params.size):
        up, down = params.copy(), params.copy()
        up[k] += h
        down[k] -= h
        fdp[k] = (problem.action(path, up, beta) - problem.action(path, down, beta)) / (2 * h)
    scale = np.abs(fd).max()
    np.testing.assert_allclose(gpath, fd, rtol=1e-6, atol=1e-7 * scale)
    np.testing.assert_allclose(gparams, fdp, rtol=1e-6, atol=1e-7 * scale)


def test_lorentzian_action_by_hand():
    """D = 4 linear model, m = 1, two observations; every number written out."""
    model = get_model("linear")
    y = np.full((2, 4), np.nan)
    mask = np.zeros((2, 4), bool)
    y[0, 1], mask[0, 1] = 1.0, True
    y[1, 3], mask[1, 3] = -0.5, True
    dt, Rm, Rf = 0.1, 2.0, 10.0
    problem = Problem(model, Observations(y, mask, dt), Rm=Rm, Rf=Rf, measurement="lorentzian")
    path = np.array([[0.0, 2.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.5]])
    p = np.array([0.0])
    # Measurement: 4 log(1 + (Rm/2)(y - x)^2): (1 - 2)^2 = 1 and (-0.5 - 0.5)^2 = 1.
    meas = 4 * np.log(1 + 1.0) * 2
    # F_b = -x_b + 0.6 x_{b+1} - 0.3 x_{b-1}.
    F0 = np.array([0.0 + 0.6 * 2.0 - 0.3 * 0.0, -2.0 + 0.6 * 0.0 - 0.3 * 0.0, 0.0 + 0.6 * 0.0 - 0.3 * 2.0,
                   0.0 + 0.6 * 0.0 - 0.3 * 0.0])  # fmt: skip
    F1 = np.array([-1.0 + 0.6 * 0.0 - 0.3 * 0.5, 0.0 + 0.6 * 0.0 - 0.3 * 1.0, 0.0 + 0.6 * 0.5 - 0.3 * 0.0,
                   -0.5 + 0.6 * 1.0 - 0.3 * 0.0])  # fmt: skip
    g = path[1] - path[0] - dt / 2 * (F0 + F1)
    expected = meas + Rf / 2 * np.sum(g**2)
    got_meas, got_model = problem.action_parts(path, p)
    assert got_meas == pytest.approx(meas, rel=1e-14)
    assert got_meas + got_model == pytest.approx(expected, rel=1e-14)
    # The model term scales with beta, the measurement term does not.
    assert problem.action(path, p, beta=0.25) == pytest.approx(meas + 0.25 * (expected - meas), rel=1e-14)
