"""Bulk and tail effective sample sizes and rank-normalised split R-hat of many values at
once: arviz 0.23's algorithm (Vehtari, Gelman, Simpson, Carpenter & Buerkner 2021),
vectorised over the values.

``arviz.ess`` and ``arviz.rhat`` loop over the values of a variable in Python and run
Geyer's initial monotone sequence with one ``np.mean`` per lag. Measured on the main
job's shape (1,621 values, 4 chains x 2,000 draws; ``benchmarks/bench_diagnostics.py``)
the three take 13.0 s with arviz and 6.7 s here for AR(1) chains of autocorrelation
0.5, 16.3 s and 6.2 s at 0.95 (arviz's loop runs longer the slower a chain mixes). Here
the same arithmetic runs on every value at once (ranks, the normal scores, the FFT
autocovariances and every mean are batched numpy calls that reduce each value's numbers
in the same order as arviz's per-value calls; the Geyer sequence is a jitted loop of the
same scalar operations), so the results equal arviz's bit for bit
(``tests/test_ess.py`` checks that against ``arviz.ess`` / ``arviz.rhat``).

Every function takes ``x : (S, chain, draw)`` and returns one float per value (``S``);
a value with a non-finite draw gets NaN, as in arviz.
"""

from __future__ import annotations

import functools

import numpy as np

from depi._jit import jit

# scipy is imported where it is used: scipy.stats takes 0.7-0.9 s to import (the tail
# ESS's quantiles), and every workflow job imports this module (through depi.draws),
# most of them without using it.

__all__ = ["ess_bulk", "ess_tail", "rhat"]

#: Blom's offset of the rank back-transformation (arviz's ``_backtransform_ranks``).
_BLOM = 3 / 8
#: Tail probabilities of the tail ESS.
TAIL = (0.05, 0.95)


def _split(x: np.ndarray) -> np.ndarray:
    """Each chain's first and last halves as chains of their own (first halves first)."""
    half = x.shape[2] // 2
    return np.concatenate([x[:, :, :half], x[:, :, -half:]], axis=1)


def _average_ranks(rows: np.ndarray) -> np.ndarray:
    """Ranks 1..n of each row's values, ties given their mean rank: scipy's
    ``rankdata(method="average")`` (the first rank of a run of equal values + (its
    length - 1) / 2, exact), from an unstable sort, which is 3 times faster than the
    stable one scipy takes and leaves a run's ranks unchanged."""
    order = np.argsort(rows, axis=1)
    ordered = np.take_along_axis(rows, order, axis=1)
    new = np.ones(rows.shape, dtype=bool)
    new[:, 1:] = ordered[:, 1:] != ordered[:, :-1]
    last_of_run = np.ones(rows.shape, dtype=bool)
    last_of_run[:, :-1] = new[:, 1:]
    rank = np.arange(1, rows.shape[1] + 1, dtype=float)
    first = np.maximum.accumulate(np.where(new, rank, 0.0), axis=1)
    last = np.minimum.accumulate(np.where(last_of_run, rank, np.inf)[:, ::-1], axis=1)[:, ::-1]
    out = np.empty(rows.shape)
    np.put_along_axis(out, order, first + (last - first) / 2, axis=1)
    return out


def _z_scale(x: np.ndarray) -> np.ndarray:
    """Normal scores of the ranks (average ties) of each value's pooled draws
    (``scipy.stats.norm.ppf`` is ``scipy.special.ndtri``)."""
    from scipy.special import ndtri

    rank = _average_ranks(x.reshape(x.shape[0], -1))
    size = rank.shape[1]
    return ndtri((rank - _BLOM) / (size - 2 * _BLOM + 1)).reshape(x.shape)


def _over_chains(a: np.ndarray) -> np.ndarray:
    """``a : (S, chain, k)`` -> (S, k): the mean over chains, summed in the order
    ``np.mean`` sums one value's chains (a contiguous row per value and k)."""
    return np.ascontiguousarray(np.swapaxes(a, 1, 2)).mean(axis=2)


@jit
def _variance(row, ddof):
    """arviz's ``stats_variance_1d``: the one-pass sums, in its order."""
    s = 0.0
    ss = 0.0
    for v in row:
        s = s + v
        ss = ss + v * v
    n = row.shape[0]
    var = ss / n - (s / n) ** 2
    return var * (n / (n - ddof))


@jit
def _variances(rows, ddof):
    out = np.empty(rows.shape[0])
    for i in range(rows.shape[0]):
        out[i] = _variance(rows[i], ddof)
    return out


@jit
def _geyer(mean_acov, mean_var, var_plus, n_draw):
    """Geyer's initial positive, then monotone, sequence of one value's autocorrelations
    from its chain-averaged autocovariances (arviz ``_ess``); (rho_hat, max_t)."""
    rho = np.zeros(n_draw)
    even = 1.0
    rho[0] = even
    odd = 1.0 - (mean_var - mean_acov[1]) / var_plus
    rho[1] = odd
    t = 1
    while t < (n_draw - 3) and (even + odd) > 0.0:
        even = 1.0 - (mean_var - mean_acov[t + 1]) / var_plus
        odd = 1.0 - (mean_var - mean_acov[t + 2]) / var_plus
        if (even + odd) >= 0:
            rho[t + 1] = even
            rho[t + 2] = odd
        t += 2
    max_t = t - 2
    if even > 0:
        rho[max_t + 1] = even
    t = 1
    while t <= max_t - 2:
        if (rho[t + 1] + rho[t + 2]) > (rho[t - 1] + rho[t]):
            rho[t + 1] = (rho[t - 1] + rho[t]) / 2.0
            rho[t + 2] = rho[t + 1]
        t += 2
    return rho, max_t


def _ess(x: np.ndarray) -> np.ndarray:
    """arviz ``_ess`` of every value of ``x : (S, chain, draw)`` (chains already split)."""
    from scipy.fftpack import next_fast_len  # arviz's: 5-smooth lengths (scipy.fft's are 11-smooth)

    x = np.asarray(x, dtype=float)
    S, n_chain, n_draw = x.shape
    out = np.full(S, np.nan)
    flat = x.reshape(S, -1)
    finite = ~np.isnan(flat).any(axis=1)
    flat_range = np.max(flat, axis=1) - np.min(flat, axis=1)
    constant = finite & (flat_range < np.finfo(float).resolution)
    out[constant] = x[0].size
    todo = np.nonzero(finite & ~constant)[0]
    if todo.size == 0:
        return out
    y = x[todo]
    centred = y - y.mean(axis=2, keepdims=True)
    m = next_fast_len(2 * n_draw)
    f = np.fft.rfft(centred, n=m, axis=2)
    f *= np.conjugate(f)
    acov = np.fft.irfft(f, n=m, axis=2)[:, :, :n_draw]
    acov /= n_draw
    chain_mean = y.mean(axis=2)
    mean_acov = _over_chains(acov)
    mean_var = mean_acov[:, 0] * n_draw / (n_draw - 1.0)
    var_plus = mean_var * (n_draw - 1.0) / n_draw
    if n_chain > 1:
        var_plus += _variances(np.ascontiguousarray(chain_mean), 1)
    total = n_chain * n_draw
    floor = 1 / np.log10(total)
    for j, i in enumerate(todo):
        rho, max_t = _geyer(mean_acov[j], mean_var[j], var_plus[j], n_draw)
        tau = -1.0 + 2.0 * np.sum(rho[: max_t + 1]) + np.sum(rho[max_t + 1 : max_t + 2])
        tau = max(tau, floor)
        out[i] = np.nan if np.isnan(rho).any() else total / tau
    return out


def _valid(x: np.ndarray, min_chains: int) -> np.ndarray:
    """Per value: no NaN draw (arviz's ``not_valid`` returns NaN for it)."""
    if x.shape[1] < min_chains or x.shape[2] < 4:
        return np.zeros(x.shape[0], dtype=bool)
    return ~np.isnan(x.reshape(x.shape[0], -1)).any(axis=1)


#: Draws per block of values: the batched arrays (ranks, FFTs) stay near 100 MB each.
BLOCK_DRAWS = 1 << 22


def _blocks(fn):
    """Apply ``fn`` to blocks of values of ``x : (S, chain, draw)`` (each value's result
    depends on its own draws only, so blocking changes no bit), bounding the memory."""

    @functools.wraps(fn)
    def blocked(x, *args):
        x = np.asarray(x, dtype=float)
        if x.ndim != 3:
            raise ValueError(f"x: need shape (value, chain, draw), got {x.shape}")
        step = max(1, BLOCK_DRAWS // max(1, x.shape[1] * x.shape[2]))
        if x.shape[0] <= step:
            return fn(x, *args)
        return np.concatenate([fn(x[i : i + step], *args) for i in range(0, x.shape[0], step)])

    return blocked


@_blocks
def ess_bulk(x) -> np.ndarray:
    """Bulk ESS (rank-normalised split chains) of every value of ``x : (S, chain, draw)``;
    ``arviz.ess(..., method="bulk")``."""
    out = np.full(x.shape[0], np.nan)
    ok = np.nonzero(_valid(x, 1))[0]
    if ok.size:
        out[ok] = _ess(_z_scale(_split(x[ok])))
    return out


@_blocks
def ess_tail(x, prob=TAIL) -> np.ndarray:
    """Tail ESS: the smaller ESS of the indicators of the ``prob`` quantiles (split
    chains); ``arviz.ess(..., method="tail")``."""
    from scipy.stats.mstats import mquantiles  # arviz's quantiles (R's type 7)

    out = np.full(x.shape[0], np.nan)
    ok = np.nonzero(_valid(x, 1))[0]
    if ok.size == 0:
        return out
    y = x[ok]
    pooled = y.reshape(y.shape[0], -1)
    each = []
    for p in prob:
        q = np.array([mquantiles(row, p, alphap=1, betap=1)[0] for row in pooled])
        each.append(_ess(_split(y <= q[:, None, None])))
    low, high = each
    # min(low, high) as Python's min takes it (the first unless the second is smaller).
    out[ok] = np.where(high < low, high, low)
    return out


def _rhat(x: np.ndarray) -> np.ndarray:
    """arviz ``_rhat`` of every value of ``x : (S, chain, draw)``."""
    S, n_chain, n = x.shape
    chain_mean = x.mean(axis=2)
    chain_var = _variances(np.ascontiguousarray(x.reshape(S * n_chain, n)), 1).reshape(S, n_chain)
    between = n * _variances(np.ascontiguousarray(chain_mean), 1)
    within = chain_var.mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):  # a constant value: NaN, as in arviz
        return np.sqrt((between / within + n - 1) / n)


@_blocks
def rhat(x) -> np.ndarray:
    """Rank-normalised split R-hat, the larger of the bulk and the folded (tail) one, of
    every value of ``x : (S, chain, draw)``; ``arviz.rhat`` (method "rank")."""
    out = np.full(x.shape[0], np.nan)
    ok = np.nonzero(_valid(x, 2))[0]
    if ok.size == 0:
        return out
    split = _split(x[ok])
    bulk = _rhat(_z_scale(split))
    median = np.median(split.reshape(split.shape[0], -1), axis=1)
    tail = _rhat(_z_scale(np.abs(split - median[:, None, None])))
    out[ok] = np.where(tail > bulk, tail, bulk)
    return out
