"""RK4 is 4th order; the vector field matches the reference; known inputs are interpolated
linearly at the half steps."""

import naive
import numpy as np

from depi.models import get_model
from depi.models.userfile import load_model_file
from depi.twin import integrate


def test_vector_field_matches_reference():
    model = get_model("lorenz96")
    rng = np.random.default_rng(0)
    x, p = rng.normal(0, 3, 11), np.array([8.17])
    out = np.empty(11)
    model.kernels.vector_field(x, p, np.zeros(0), model.read_table(11), out)
    np.testing.assert_allclose(out, naive.lorenz96_F(x, p), rtol=1e-14)


def test_rk4_convergence_order():
    model = get_model("lorenz96")
    rng = np.random.default_rng(1)
    x0, p, T = rng.normal(0, 3, 10), np.array([8.17]), 1.0
    reference = integrate(model, x0, p, T / 4096, 4096)[-1]
    errors = [np.abs(integrate(model, x0, p, T / n, n)[-1] - reference).max() for n in (50, 100, 200, 400)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 4.0) < 0.3), orders


DRIVEN = """
PARAMETERS = {"a": (0.0, 2.0)}
INPUTS = ("u",)
COMPONENTS = ("x",)


def reads(D):
    import numpy as np
    return np.zeros((1, 1), dtype=np.int64)


def component(x, p, u, b, reads):
    return p[0] * u[0]


def component_grad(x, p, u, b, reads, dx, dp):
    dx[0] = 0.0
    dp[0] = u[0]
"""


def test_rk4_uses_the_linear_interpolation_of_the_inputs(tmp_path):
    """dx/dt = a u(t): RK4 with u linear between grid points is Simpson's rule on that
    interpolant, so x(n) is exactly the trapezoidal sum of a u over the grid."""
    path = tmp_path / "driven.py"
    path.write_text(DRIVEN)
    model = load_model_file(str(path))
    dt, steps = 0.1, 50
    u = np.sin(3.0 * dt * np.arange(steps + 1))[:, None] + 2.0
    x = integrate(model, [0.5], [1.5], dt, steps, u)[:, 0]
    expected = 0.5 + np.concatenate([[0.0], np.cumsum(1.5 * dt * 0.5 * (u[:-1, 0] + u[1:, 0]))])
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-12)
    # The input at the left point only (no interpolation) gives a clearly different path.
    assert np.abs(x - (0.5 + np.concatenate([[0.0], np.cumsum(1.5 * dt * u[:-1, 0])]))).max() > 1e-3
