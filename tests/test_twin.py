"""Twin data: seeded, the paper's observation pattern, noise of the stated size."""

import numpy as np
from conftest import twin_settings

from depi.models import get_model
from depi.twin import integrate, make_twin

PAPER_SET = [0, 3, 5, 8, 10, 13, 15, 18]


def test_reproducible_and_seed_dependent():
    model = get_model("lorenz96")
    a, b = (make_twin(model, 20, [8.17], **twin_settings(seed=3)) for _ in range(2))
    np.testing.assert_array_equal(a.truth, b.truth)
    np.testing.assert_array_equal(a.obs.y, b.obs.y)
    c = make_twin(model, 20, [8.17], **twin_settings(seed=4))
    assert not np.allclose(a.truth, c.truth)


def test_paper_pattern_and_noise():
    model = get_model("lorenz96")
    twin = make_twin(model, 20, [8.17], **twin_settings(m=80, m_pred=40, sigma=0.353, seed=0))
    assert twin.truth.shape == (121, 20) and twin.obs.y.shape == (81, 20)
    np.testing.assert_allclose(twin.t[[0, 80, 120]], [0.0, 4.0, 6.0])
    rows, cols = np.nonzero(twin.obs.mask)
    assert set(rows) == set(range(0, 81, 2)) and sorted(set(cols)) == PAPER_SET
    assert twin.obs.mask.sum() == 41 * 8
    resid = (twin.obs.y - twin.truth[:81])[twin.obs.mask]
    # 328 draws of N(0, 0.353^2): the sample sd is within 4 standard errors (sd / sqrt(2N)).
    assert abs(resid.std() - 0.353) < 4 * 0.353 / np.sqrt(2 * resid.size)
    assert np.isnan(twin.obs.y[~twin.obs.mask]).all()


def test_truth_follows_the_model_on_the_attractor():
    model = get_model("lorenz96")
    twin = make_twin(model, 20, [8.17], **twin_settings(seed=1))
    again = integrate(model, twin.truth[0], [8.17], 0.05, 120)
    np.testing.assert_allclose(again, twin.truth, rtol=0, atol=1e-12)
    # On the attractor: typical Lorenz96 (f ~ 8) mean about 2.3 and sd about 3.6.
    assert 1.0 < twin.truth.mean() < 3.5 and 2.5 < twin.truth.std() < 4.5
