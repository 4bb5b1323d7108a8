"""Relaxations of the action: the gradient flow and L-BFGS reach the same minima."""

import numpy as np
import pytest
from conftest import twin_settings

from depi.landscape import distinct_minima, fraction_at_lowest
from depi.models import get_model
from depi.problem import Problem, random_start
from depi.relax import hessian_sparsity, relax
from depi.twin import make_twin

L96 = get_model("lorenz96")


def small(D, m, observed, Rf=100.0):
    twin = make_twin(L96, D, [8.17], **twin_settings(m=m, m_pred=0, observed=observed, seed=1))
    return Problem(L96, twin.obs, Rm=50.0, Rf=Rf, measurement="gaussian")


@pytest.mark.parametrize("D, m, observed", [(6, 10, [0, 2, 4]), (8, 16, [0, 2, 3, 5, 6]), (10, 20, [0, 3, 5, 8])])
def test_flow_and_lbfgs_reach_the_same_minima(D, m, observed):
    problem = small(D, m, observed)
    for i in range(5):
        path, params = random_start(problem, np.random.default_rng([3, i]))
        start = problem.action(path, params)
        flow = relax(problem, path, params, "flow", gtol=1e-6)
        qn = relax(problem, path, params, "lbfgs", gtol=1e-6)
        # The flow stops where the norm reaches gtol; L-BFGS-B may stop on ftol a little above.
        assert flow.gradient_norm <= 1.001e-6 and qn.gradient_norm < 1e-4
        assert flow.action < start  # A0 is a Lyapunov function of the flow
        assert flow.action == pytest.approx(qn.action, abs=1e-8, rel=1e-10)
        np.testing.assert_allclose(flow.path, qn.path, atol=1e-5)
        np.testing.assert_allclose(flow.params, qn.params, atol=1e-5)


def test_flow_finds_distinct_minima_where_they_exist():
    """Few observations and a stiff model term: several minima from random starts, and
    the flow's stationary points are minima the quasi-Newton method confirms from there."""
    problem = small(10, 40, [0, 5], Rf=500.0)
    actions = []
    for i in range(6):
        path, params = random_start(problem, np.random.default_rng([5, i]))
        r = relax(problem, path, params, "flow", gtol=1e-5)
        again = relax(problem, r.path, r.params, "lbfgs", gtol=1e-6)
        assert again.action == pytest.approx(r.action, abs=1e-6)
        actions.append(r.action)
    assert distinct_minima(actions) >= 2


def test_hessian_sparsity_covers_the_hessian():
    problem = small(6, 5, [0, 3])
    rng = np.random.default_rng(0)
    path, params = rng.normal(0, 3, (6, 6)), np.array([8.0])
    z0 = np.concatenate([path.ravel(), params])
    h = 1e-5
    n = path.size
    H = np.empty((z0.size, z0.size))
    for j in range(z0.size):
        up, down = z0.copy(), z0.copy()
        up[j] += h
        down[j] -= h
        gu = np.concatenate([g.ravel() for g in problem.gradient(up[:n].reshape(6, 6), up[n:])[1:]])
        gd = np.concatenate([g.ravel() for g in problem.gradient(down[:n].reshape(6, 6), down[n:])[1:]])
        H[:, j] = (gu - gd) / (2 * h)
    pattern = hessian_sparsity(problem).toarray() > 0
    assert not np.any((np.abs(H) > 1e-6) & ~pattern)
    assert pattern.mean() < 0.6  # and it is sparse


def test_minima_counting():
    a = [10.0, 10.004, 25.0, 25.001, 40.0]
    assert distinct_minima(a, atol=0.01) == 3
    assert fraction_at_lowest(a, atol=0.01) == pytest.approx(0.4)
    with pytest.raises(ValueError, match="method"):
        relax(small(6, 5, [0]), np.zeros((6, 6)), [8.0], method="newton")


@pytest.mark.parametrize("method", ["flow", "lbfgs", "gn"])
def test_relaxations_honour_per_component_weights(method):
    """On the linear model A0 is quadratic, so its one minimum is the exact posterior
    mean (naive.gaussian_posterior, which weighs each component itself): every
    relaxation method must land there with unequal Rm and Rf per component, and not at
    the minimum of the equally weighted action."""
    import naive

    from depi.problem import Observations

    D, m = 4, 10
    rng = np.random.default_rng(11)
    mask = np.zeros((m + 1, D), bool)
    mask[::2, :] = True
    y = np.where(mask, rng.normal(1.0, 1.0, size=(m + 1, D)), np.nan)
    weighted = Problem(get_model("linear"), Observations(y, mask, 0.3), Rm=(4.0, 1.0, 9.0, 2.5),
                       Rf=(4.0, 16.0, 1.0, 8.0), measurement="gaussian")  # fmt: skip
    equal = Problem(get_model("linear"), Observations(y, mask, 0.3), Rm=4.0, Rf=4.0, measurement="gaussian")
    path, params = random_start(weighted, rng)
    r = relax(weighted, path, params, method=method, gtol=1e-8)
    z = np.concatenate([r.path.ravel(), r.params])
    mode, _ = naive.gaussian_posterior(weighted)
    other, _ = naive.gaussian_posterior(equal)
    np.testing.assert_allclose(z, mode, rtol=0, atol=1e-6)
    assert np.abs(other - mode).max() > 1e-2  # the weights move the minimum
