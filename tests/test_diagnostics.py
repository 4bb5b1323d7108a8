"""Convergence diagnostics see agreeing chains, disagreeing chains and split basins."""

import numpy as np
import pytest

from depi.diagnostics import convergence, different_basins


def test_agreeing_and_disagreeing_chains():
    rng = np.random.default_rng(0)
    draws = rng.normal(size=(4, 1000, 3))
    d = convergence(draws, ["a", "b", "c"])
    assert d["rhat_max"] < 1.01
    # Independent draws: ESS about the number of draws (4000), within Monte Carlo error.
    assert 3000 < d["ess_min"] < 5000 and 3000 < d["ess_tail_min"] < 5000
    draws[1, :, 2] += 3.0  # one chain elsewhere in one coordinate
    d = convergence(draws, ["a", "b", "c"])
    assert d["rhat_max"] > 1.1 and d["rhat_max_where"] == "c"
    with pytest.raises(ValueError, match="draws"):
        convergence(draws[:1], ["a", "b", "c"])


def test_different_basins():
    rng = np.random.default_rng(1)
    same = 950.0 + 28.0 * rng.standard_normal((4, 1000))
    assert not different_basins(same)[0]
    apart = same.copy()
    apart[0] += 54.0  # the main experiment's wrong-basin chain: 54 above, spread 28
    verdict, rhat = different_basins(apart)
    assert verdict and rhat > 1.1
