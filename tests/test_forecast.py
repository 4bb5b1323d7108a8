"""Forecasts integrate each end state with its own parameters."""

import numpy as np

from depi.forecast import forecast
from depi.models import get_model
from depi.twin import integrate


def test_ensemble_and_mean_forecast():
    model = get_model("lorenz96")
    rng = np.random.default_rng(0)
    ends = rng.normal(2, 3, size=(5, 8))
    params = rng.uniform(7.5, 8.5, size=(5, 1))
    fc = forecast(model, ends, params, 0.05, 40)
    assert fc.ensemble.shape == (5, 41, 8)
    for e in range(5):
        np.testing.assert_array_equal(fc.ensemble[e], integrate(model, ends[e], params[e], 0.05, 40))
    np.testing.assert_array_equal(fc.from_mean, integrate(model, ends.mean(0), params.mean(0), 0.05, 40))
    np.testing.assert_allclose(fc.field("mean"), fc.ensemble.mean(0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fc.field("rms"), fc.ensemble.std(0), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(fc.field("mean")[0], ends.mean(0), rtol=1e-12)
