"""RK4 is 4th order; the vector field matches the reference."""

import naive
import numpy as np

from depi.models import get_model
from depi.twin import integrate


def test_vector_field_matches_reference():
    model = get_model("lorenz96")
    rng = np.random.default_rng(0)
    x, p = rng.normal(0, 3, 11), np.array([8.17])
    out = np.empty(11)
    model.kernels.vector_field(x, p, model.read_table(11), out)
    np.testing.assert_allclose(out, naive.lorenz96_F(x, p), rtol=1e-14)


def test_rk4_convergence_order():
    model = get_model("lorenz96")
    rng = np.random.default_rng(1)
    x0, p, T = rng.normal(0, 3, 10), np.array([8.17]), 1.0
    reference = integrate(model, x0, p, T / 4096, 4096)[-1]
    errors = [np.abs(integrate(model, x0, p, T / n, n)[-1] - reference).max() for n in (50, 100, 200, 400)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 4.0) < 0.3), orders
