"""Convergence diagnostics of Markov chains, from blackjax (Vehtari, Gelman,
Simpson, Carpenter and Burkner 2021, "Rank-normalization, folding, and
localization"), for draws of shape (chains, draws): the rank-normalised split
R-hat, the bulk and the tail effective sample sizes; and the highest-density
interval of draws."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from .._runtime import cache as _cache
from .sample import blackjax

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

NAMES = ("rhat", "ess_bulk", "ess_tail")  # blackjax.diagnostics' names, the order of `diagnose`'s columns


@jax.jit
def _kernel(x):
    d = blackjax().diagnostics
    return jax.vmap(lambda a: jnp.stack([getattr(d, name)(a) for name in NAMES]))(x)


def diagnose(x):
    """(K, 3) float array: R-hat, bulk and tail ESS (columns in `NAMES`' order) of
    each of the K sets of draws x (K, C, D), in one compiled program (through the
    export cache where one is active). A row is NaN where its draws are constant
    or a chain has fewer than 4 (nothing to diagnose)."""
    x = np.asarray(x, float)
    if x.ndim != 3:
        raise ValueError(f"draws must have shape (parameters, chains, draws), got {x.shape}")
    out = np.full((len(x), len(NAMES)), math.nan)
    ok = (x.shape[2] >= 4) & (np.ptp(x.reshape(len(x), -1), axis=1) > 0)
    if ok.any():
        out[ok] = np.asarray(_cache.call("chain diagnostics", _kernel, {}, (jnp.asarray(x[ok]),),
                                         lambda leaves: leaves[0]))
    return out


def rhat(x: ArrayLike) -> float:
    """Rank-normalised split R-hat of draws x (C, D).

    The larger of the bulk's and the folded draws' (the tails'). 1 at
    convergence; NaN for constant draws or chains of fewer than 4 draws.

    Args:
        x (ArrayLike): (chains, draws) draws of one parameter, in any unit.

    Returns:
        rhat (float): the R-hat (dimensionless).

    Raises:
        ValueError: when x is not of shape (chains, draws).
    """
    return float(diagnose(np.asarray(x, float)[None])[0, 0])


def ess(x: ArrayLike) -> float:
    """Bulk effective sample size of draws x (C, D).

    From the rank-normalised split chains: how well the draws give the centre of
    the posterior (its mean and median). NaN for constant draws.

    Args:
        x (ArrayLike): the draws, as for `rhat`.

    Returns:
        ess (float): the effective number of independent draws.

    Raises:
        ValueError: as `rhat` raises it.
    """
    return float(diagnose(np.asarray(x, float)[None])[0, 1])


def ess_tail(x: ArrayLike) -> float:
    """Tail effective sample size of draws x (C, D).

    The smaller of those of the 5 % and 95 % quantiles: how well the draws give
    the ends of a 90 % interval. NaN for constant draws.

    Args:
        x (ArrayLike): the draws, as for `rhat`.

    Returns:
        ess (float): the effective number of independent draws in the tails.

    Raises:
        ValueError: as `rhat` raises it.
    """
    return float(diagnose(np.asarray(x, float)[None])[0, 2])


def hpd_interval(x, level):
    """(low, high): the shortest interval holding a fraction `level` of the draws x
    (any shape): the highest posterior density interval of a unimodal posterior."""
    x = np.sort(np.ravel(x))
    m = min(x.size, math.ceil(level * x.size))
    i = int(np.argmin(x[m - 1:] - x[:x.size - m + 1]))
    return float(x[i]), float(x[i + m - 1])
