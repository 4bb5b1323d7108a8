"""Streaming moments against two-pass NumPy, and exact merging."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from depi.moments import Moments, merge_all


def streamed(samples):
    mom = Moments.empty(samples.shape[1])
    for z in samples:
        mom.add(z)
    return mom


def assert_moments_close(a, b, rtol=1e-9):
    assert a.count == b.count
    var = b.m2 / b.count
    # Natural scale of each sum: n sd^p (the mean's: its magnitude plus sd).
    scales = {"mean": np.abs(b.mean) + np.sqrt(var), "m2": b.count * var, "m3": b.count * var**1.5,
              "m4": b.count * var**2}  # fmt: skip
    for name, scale in scales.items():
        err = np.abs(getattr(a, name) - getattr(b, name))
        assert np.all(err <= rtol * scale), (name, err, scale)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 300), split=st.integers(1, 299), seed=st.integers(0, 2**32 - 1),
       offset=st.sampled_from([0.0, 1e3, -1e6]))  # fmt: skip
def test_streaming_and_merge_match_two_pass(n, split, seed, offset):
    rng = np.random.default_rng(seed)
    samples = offset + rng.gamma(2.0, 1.5, size=(n, 3))
    ref = Moments.of_samples(samples)
    assert_moments_close(streamed(samples), ref, rtol=1e-7)
    k = min(split, n - 1)
    assert_moments_close(streamed(samples[:k]).merge(streamed(samples[k:])), ref, rtol=1e-7)


def test_statistics_of_known_distribution():
    rng = np.random.default_rng(0)
    samples = rng.exponential(1.0, size=(400_000, 1))  # skewness 2, excess kurtosis 6
    mom = merge_all([streamed(part) for part in np.array_split(samples, 4)])
    assert mom.mean[0] == pytest.approx(1.0, abs=0.01)
    assert mom.rms[0] == pytest.approx(1.0, abs=0.01)
    assert mom.skewness[0] == pytest.approx(2.0, abs=0.1)
    assert mom.kurtosis[0] == pytest.approx(6.0, abs=1.0)


def test_stable_far_from_zero():
    """Raw power sums would lose everything here; central sums keep the variance."""
    rng = np.random.default_rng(1)
    samples = 1e8 + rng.normal(0.0, 1e-3, size=(10_000, 1))
    mom = streamed(samples)
    assert mom.rms[0] == pytest.approx(samples.std(), rel=1e-6)


def test_merge_with_empty_and_size_mismatch():
    a = streamed(np.arange(6.0).reshape(3, 2))
    assert_moments_close(a.merge(Moments.empty(2)), a)
    assert_moments_close(Moments.empty(2).merge(a), a)
    with pytest.raises(ValueError, match="moments"):
        a.merge(Moments.empty(3))
