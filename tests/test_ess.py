"""depi.ess against arviz itself: bulk and tail ESS and rank-normalised R-hat of many
values at once equal ``arviz.ess`` / ``arviz.rhat`` on the same draws bit for bit, on
chains that are independent, autocorrelated, nearly constant, tied, apart, heavy-tailed,
holding a NaN, too short, of odd and even lengths, in blocks or whole."""

import arviz as az
import numpy as np
import pytest

from depi import diagnostics, ess


def ar1(rng, S, chains, n, phi):
    """S values of ``chains`` AR(1) chains of n draws: (chain, draw, S)."""
    x = np.zeros((chains, n, S))
    e = rng.normal(size=(chains, n, S))
    x[:, 0] = e[:, 0]
    for t in range(1, n):
        x[:, t] = phi * x[:, t - 1] + e[:, t]
    return x


def awkward(rng, chains, n, phi) -> np.ndarray:
    """(chain, draw, S) with the cases arviz treats specially, one per column, then
    ordinary AR(1) columns."""
    d = ar1(rng, 24, chains, n, phi)
    d[:, :, 0] = 3.0  # constant: ESS is the draw count, R-hat NaN
    d[:, :, 1] = 3.0 + 1e-17 * rng.normal(size=(chains, n))  # within float resolution of constant
    d[:, :, 2] = np.round(d[:, :, 2])  # ties: average ranks
    d[:, :, 3] = rng.random((chains, n)) < 0.03  # a rare indicator
    d[0, n // 2, 4] = np.nan  # one NaN: that value's results NaN
    d[:, :, 5] += 5.0 * np.arange(chains)[:, None]  # chains apart: R-hat large
    d[:, :, 6] = rng.standard_cauchy(size=(chains, n))  # heavy tails
    d[:, :, 7] = np.cumsum(rng.normal(size=(chains, n)), axis=1)  # a random walk: long autocorrelation
    return d


def arviz_all(d: np.ndarray) -> list[np.ndarray]:
    ds = az.convert_to_dataset(d)
    return [az.ess(ds, method="bulk")["x"].values, az.ess(ds, method="tail")["x"].values, az.rhat(ds)["x"].values]


def ours_all(d: np.ndarray) -> list[np.ndarray]:
    x = np.moveaxis(d, 2, 0)  # a strided view: the functions must not depend on the layout
    return [ess.ess_bulk(x), ess.ess_tail(x), ess.rhat(x)]


@pytest.mark.parametrize(
    ("chains", "n", "phi"),
    # 687 draws: split halves of 343, FFT length 720 (5-smooth, arviz's) where scipy.fft would take 686
    [(4, 1000, 0.9), (4, 687, 0.5), (2, 401, 0.0), (8, 33, 0.99), (3, 7, 0.3), (2, 4, 0.0)],
)
def test_equal_to_arviz_bit_for_bit(chains, n, phi):
    rng = np.random.default_rng(chains * 10_000 + n)
    d = awkward(rng, chains, n, phi)
    with np.errstate(invalid="ignore", divide="ignore"):
        expected = arviz_all(d)
    got = ours_all(d)
    for name, e, g in zip(("ess_bulk", "ess_tail", "rhat"), expected, got):
        assert g.shape == e.shape == (d.shape[2],)
        np.testing.assert_array_equal(g, e, err_msg=f"{name}, {chains} chains x {n} draws, phi {phi}", strict=True)
    # The special columns behave as described (so the comparison above covers them).
    bulk, tail, rhat = got
    assert bulk[0] == chains * (n // 2) * 2 and np.isnan(rhat[0])
    assert np.isnan(bulk[4]) and np.isnan(tail[4]) and np.isnan(rhat[4])
    if n >= 400:  # long enough for R-hat to tell chains apart from chains that agree
        assert rhat[5] > 1.5 and np.nanmax(rhat[8:]) < 1.1, (rhat[5], np.nanmax(rhat[8:]))


def test_too_few_chains_or_draws_give_nan_as_in_arviz():
    rng = np.random.default_rng(3)
    one_chain = rng.normal(size=(1, 50, 3))
    assert np.isnan(ess.rhat(np.moveaxis(one_chain, 2, 0))).all()
    np.testing.assert_array_equal(ess.ess_bulk(np.moveaxis(one_chain, 2, 0)), arviz_all(one_chain)[0])
    short = rng.normal(size=(2, 3, 3))
    for ours, theirs in zip(ours_all(short), arviz_all(short)):
        assert np.isnan(ours).all() and np.isnan(theirs).all()


def test_blocks_change_no_bit(monkeypatch):
    """Values are done in blocks bounding the memory; a block of one value or of all."""
    rng = np.random.default_rng(7)
    x = np.moveaxis(ar1(rng, 13, 4, 200, 0.8), 2, 0)
    whole = [f(x) for f in (ess.ess_bulk, ess.ess_tail, ess.rhat)]
    monkeypatch.setattr(ess, "BLOCK_DRAWS", 4 * 200 * 3)  # 3 values a block, the last one shorter
    for f, w in zip((ess.ess_bulk, ess.ess_tail, ess.rhat), whole):
        np.testing.assert_array_equal(f(x), w, strict=True)


def test_shape_is_checked():
    with pytest.raises(ValueError, match=r"x: need shape \(value, chain, draw\)"):
        ess.ess_bulk(np.zeros((4, 10)))


def test_convergence_reports_arviz_numbers():
    """The summary's diagnostics (depi.diagnostics.convergence) are arviz's, value by value."""
    rng = np.random.default_rng(11)
    d = ar1(rng, 20, 4, 300, 0.7)
    d[:, :, 9] += np.arange(4)[:, None]  # the worst R-hat here
    names = [f"v{i}" for i in range(20)]
    out = diagnostics.convergence(d, names)
    bulk, tail, rhat = arviz_all(d)
    np.testing.assert_array_equal(out["ess_bulk"], bulk)
    np.testing.assert_array_equal(out["ess_tail"], tail)
    np.testing.assert_array_equal(out["rhat"], rhat)
    assert out["rhat_max_where"] == "v9" and out["rhat_max"] == rhat[9]
    assert out["ess_min"] == bulk.min() and out["ess_min_where"] == names[int(bulk.argmin())]
