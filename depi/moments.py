"""Streaming central moments, exact to merge across chunks and chains.

For each of S values we keep the count n, the mean and the central sums
M_p = sum_i (z_i - mean)^p, p = 2, 3, 4, updated one sample at a time with the
one-pass formulas of Pébay (2008) / Terriberry, which never form raw power sums about
zero. Two accumulators (n_A, ...) and (n_B, ...) merge exactly (Pébay 2008, eq. 3.1):

  delta = mean_B - mean_A, n = n_A + n_B
  mean = mean_A + delta n_B / n
  M2 = M2_A + M2_B + delta^2 n_A n_B / n
  M3 = M3_A + M3_B + delta^3 n_A n_B (n_A - n_B) / n^2 + 3 delta (n_A M2_B - n_B M2_A) / n
  M4 = M4_A + M4_B + delta^4 n_A n_B (n_A^2 - n_A n_B + n_B^2) / n^3
       + 6 delta^2 (n_A^2 M2_B + n_B^2 M2_A) / n^2 + 4 delta (n_A M3_B - n_B M3_A) / n

Reported: mean, RMS about the mean sqrt(M2/n), skewness sqrt(n) M3 / M2^(3/2), excess
kurtosis n M4 / M2^2 - 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from depi._jit import jit


@jit
def accumulate(z, count, mean, m2, m3, m4):
    """Add one sample ``z : (S,)``; ``count : (1,) int64`` and the sums update in place."""
    n1 = count[0]
    n = n1 + 1
    count[0] = n
    inv_n = 1.0 / n
    c4 = n * n - 3.0 * n + 3.0
    for i in range(z.shape[0]):
        delta = z[i] - mean[i]
        dn = delta * inv_n
        dn2 = dn * dn
        term1 = delta * dn * n1
        mean[i] += dn
        m4[i] += term1 * dn2 * c4 + 6.0 * dn2 * m2[i] - 4.0 * dn * m3[i]
        m3[i] += term1 * dn * (n - 2.0) - 3.0 * dn * m2[i]
        m2[i] += term1


@dataclass
class Moments:
    """Streaming moments of S values. ``count`` samples; arrays ``(S,)`` float64."""

    count: int
    mean: np.ndarray
    m2: np.ndarray
    m3: np.ndarray
    m4: np.ndarray

    @classmethod
    def empty(cls, size: int) -> Moments:
        return cls(0, *(np.zeros(size) for _ in range(4)))

    @classmethod
    def of_samples(cls, samples: np.ndarray) -> Moments:
        """Two-pass moments of ``samples : (N, S)`` (for ensembles held in memory)."""
        samples = np.asarray(samples, dtype=np.float64)
        mean = samples.mean(axis=0)
        d = samples - mean
        d2 = d * d
        return cls(samples.shape[0], mean, d2.sum(0), (d2 * d).sum(0), (d2 * d2).sum(0))

    def add(self, z: np.ndarray) -> None:
        """Add one sample ``z : (S,)`` (Python-level; the sampler accumulates in its kernel)."""
        count = np.array([self.count], dtype=np.int64)
        accumulate(np.ascontiguousarray(z, dtype=np.float64), count, self.mean, self.m2, self.m3, self.m4)
        self.count = int(count[0])

    def merge(self, other: Moments) -> Moments:
        """The exact moments of the union of both sample sets (a new value)."""
        if self.mean.shape != other.mean.shape:
            raise ValueError(f"moments: cannot merge sizes {self.mean.shape} and {other.mean.shape}")
        na, nb = float(self.count), float(other.count)
        if nb == 0:
            return self.copy()
        if na == 0:
            return other.copy()
        n = na + nb
        delta = other.mean - self.mean
        d2 = delta * delta
        mean = self.mean + delta * (nb / n)
        m2 = self.m2 + other.m2 + d2 * (na * nb / n)
        m3 = (
            self.m3 + other.m3
            + d2 * delta * (na * nb * (na - nb) / n**2)
            + 3.0 * delta * (na * other.m2 - nb * self.m2) / n
        )  # fmt: skip
        m4 = (
            self.m4 + other.m4
            + d2 * d2 * (na * nb * (na * na - na * nb + nb * nb) / n**3)
            + 6.0 * d2 * (na * na * other.m2 + nb * nb * self.m2) / n**2
            + 4.0 * delta * (na * other.m3 - nb * self.m3) / n
        )  # fmt: skip
        return Moments(self.count + other.count, mean, m2, m3, m4)

    def copy(self) -> Moments:
        return Moments(self.count, self.mean.copy(), self.m2.copy(), self.m3.copy(), self.m4.copy())

    @property
    def rms(self) -> np.ndarray:
        """RMS about the mean, sqrt(M2 / n)."""
        return np.sqrt(self.m2 / self.count)

    @property
    def skewness(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.sqrt(self.count) * self.m3 / self.m2**1.5

    @property
    def kurtosis(self) -> np.ndarray:
        """Excess kurtosis (0 for a Gaussian)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.count * self.m4 / (self.m2 * self.m2) - 3.0


def merge_all(parts: list[Moments]) -> Moments:
    """Merge a list of accumulators, left to right (so the result is deterministic)."""
    if not parts:
        raise ValueError("moments: nothing to merge")
    out = parts[0].copy()
    for part in parts[1:]:
        out = out.merge(part)
    return out
