"""A fit's log posterior density for a sampler of one's own (`log_posterior`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import NamedTuple

import numpy as np

from .._inference import sample as _sample
from .._inference.priors import Prior, resolve
from .._physics.precision import check_x64
from .posterior import _likelihood, _natural, _target


class LogPosterior(NamedTuple):
    """A fit's log posterior density, for a sampler of one's own.

    The K coordinates z are the internal scale of the sampled parameters: theta
    (log Kv, log Kz0, the logit of a bounded parameter's position in its range,
    log tau) of the fit's free parameters, then log noise.

    Attributes:
        fn (Callable): z (K,) -> log density (up to a constant; -inf where the
            model is invalid or a prior is zero), a pure JAX function (jit, vmap,
            grad).
        names (tuple[str, ...]): the K coordinates' parameters, the fit's free
            ones, then "noise".
        start (numpy.ndarray): z at the fit (K,).
        to_natural (Callable): z (..., K) -> natural values (..., K)
            (dimensionless, as every sampled parameter).
    """

    fn: Callable
    names: tuple
    start: np.ndarray
    to_natural: Callable


def log_posterior(fit, priors: Mapping[str, Prior] | None = None) -> LogPosterior:
    """The `LogPosterior` that `JointFit.sample` samples, to use with another sampler.

    The same likelihood (the fit's objective and weights, with a free noise
    scale) and the same priors.

    Args:
        fit (JointFit): a joint fit (the result of `jaxpen.fit`).
        priors (Mapping[str, Prior] | None): as for `JointFit.sample`.

    Returns:
        log_posterior (LogPosterior): the density, its coordinates and the fit's
            point in them.

    Raises:
        PrecisionError: where float64 has been switched off.
        ValueError: when fit is not a joint fit, or a prior is refused (an
            unknown or fixed parameter, not a `jaxpen.priors` distribution, or no
            weight on the parameter's valid range).
    """
    check_x64("jaxpen.log_posterior")
    if fit.method != "joint":
        raise ValueError("log_posterior: the posterior uses the joint fit's likelihood; pass the result of jaxpen.fit")
    layout = fit.layout
    pri = resolve(layout, fit.weighted, priors)
    target, z, _ = _target(fit, pri)
    fn = lambda zz: _sample.log_density(zz, target, **_likelihood(fit))
    return LogPosterior(fn, tuple(pri), z, lambda zz: _natural(fit, np.asarray(zz, float)))
