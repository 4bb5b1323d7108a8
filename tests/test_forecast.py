"""Forecasts integrate each end state with its own parameters (and the known inputs)."""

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


def test_forecast_runs_on_with_the_known_inputs():
    """From the twin's true state at t_m with the true parameters, the forecast is the
    twin's own truth beyond the window, bit for bit: the inputs from t_m on are used, at
    the grid times and interpolated at the half steps, exactly as the twin was made."""
    from pathlib import Path

    import yaml

    from depi.config import from_dict
    from depi.experiment import twin_data

    cfg = from_dict(yaml.safe_load((Path(__file__).resolve().parents[1] / "config/test-nakl.yaml").read_text()))
    data = twin_data(cfg)
    m = data.obs.m
    fc = forecast(cfg.model.model, data.truth[m][None], data.params[None], data.obs.dt, data.m_pred,
                  inputs=data.inputs[m:])  # fmt: skip
    np.testing.assert_array_equal(fc.from_mean, data.truth[m:])
    shifted = forecast(cfg.model.model, data.truth[m][None], data.params[None], data.obs.dt, data.m_pred,
                       inputs=data.inputs[m - 100 : m - 100 + data.m_pred + 1])  # fmt: skip
    assert np.abs(shifted.from_mean - data.truth[m:]).max() > 1.0  # another current, another voltage
