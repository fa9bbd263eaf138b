"""Convergence diagnostics of Markov chains (Vehtari, Gelman, Simpson, Carpenter
and Burkner 2021, "Rank-normalization, folding, and localization"): the
rank-normalised split R-hat and the bulk effective sample size, in numpy, for
draws of shape (chains, draws); and the highest-density interval of draws."""

import math
from statistics import NormalDist

import numpy as np

_NORMAL = NormalDist()


def _split(x):
    """(2C, D // 2): each chain's first and last halves as chains of their own."""
    h = x.shape[1] // 2
    return np.concatenate([x[:, :h], x[:, x.shape[1] - h:]])


def _rank_normal(x):
    """Normal scores of the pooled ranks (ties share their mean rank), shape kept."""
    flat = x.ravel()
    order = np.argsort(flat, kind="stable")
    ranks = np.empty(flat.size)
    ranks[order] = np.arange(1, flat.size + 1)
    _, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    if counts.max() > 1:  # average ranks of ties
        ranks = (np.bincount(inverse, ranks) / counts)[inverse]
    p = (ranks - 0.375) / (flat.size + 0.25)
    return np.array([_NORMAL.inv_cdf(q) for q in p]).reshape(x.shape)


def _rhat(x):
    M, N = x.shape
    W = x.var(axis=1, ddof=1).mean()
    B = N * x.mean(axis=1).var(ddof=1)
    return float(np.sqrt(((N - 1) / N * W + B / N) / W)) if W > 0 else np.nan


def rhat(x):
    """Rank-normalised split R-hat of draws x (C, D): the larger of the bulk's and
    the folded draws' (the tails'). 1 at convergence; NaN for constant draws."""
    x = np.asarray(x, float)
    if x.shape[1] < 4 or np.ptp(x) == 0:
        return np.nan
    s = _split(x)
    return max(_rhat(_rank_normal(s)), _rhat(_rank_normal(np.abs(s - np.median(s)))))


def _ess(x):
    M, N = x.shape
    centred = x - x.mean(axis=1, keepdims=True)
    f = np.fft.rfft(centred, n=2 * N, axis=1)
    acov = np.fft.irfft(f * np.conj(f), axis=1)[:, :N] / N  # biased autocovariance of each chain
    W = acov[:, 0].mean() * N / (N - 1)
    var_plus = W * (N - 1) / N + (x.mean(axis=1).var(ddof=1) if M > 1 else 0.0)
    rho = 1.0 - (W - acov.mean(axis=0)) / var_plus
    rho[0] = 1.0
    pairs = rho[: 2 * (N // 2)].reshape(-1, 2).sum(axis=1)  # Geyer's initial positive sequence,
    negative = np.flatnonzero(pairs < 0)
    pairs = pairs[: negative[0]] if negative.size else pairs
    tau = -1.0 + 2.0 * np.minimum.accumulate(pairs).sum()  # made monotone
    return float(M * N / max(tau, 1.0 / np.log10(M * N)))


def ess(x):
    """Bulk effective sample size of draws x (C, D), from the rank-normalised split
    chains; NaN for constant draws."""
    x = np.asarray(x, float)
    if x.shape[1] < 4 or np.ptp(x) == 0:
        return np.nan
    return _ess(_rank_normal(_split(x)))


def hpd_interval(x, level):
    """(low, high): the shortest interval holding a fraction `level` of the draws x
    (any shape): the highest posterior density interval of a unimodal posterior."""
    x = np.sort(np.ravel(x))
    m = min(x.size, math.ceil(level * x.size))
    i = int(np.argmin(x[m - 1:] - x[:x.size - m + 1]))
    return float(x[i]), float(x[i + m - 1])
