"""Posterior predictive depths of new drops: `Posterior.predict` and the
`PosteriorPrediction` it returns."""

import warnings
from functools import partial
from typing import NamedTuple

import jax
import numpy as np

from .._inference.objective import _model
from .._physics.precision import check_x64
from .._runtime.batching import SMALL, bucket, is_traced, pad
from .predict import extrapolated, inputs


class PosteriorPrediction(NamedTuple):
    """Posterior predictive depths of a batch of drops (`Posterior.predict`).

    Every array has the batch shape.

    Attributes:
        depth (numpy.ndarray): posterior median of the model depth [m].
        low (numpy.ndarray): lower end of the equal-tailed credible band of the
            model depth at `level` [m].
        high (numpy.ndarray): its upper end [m].
        predictive_low (numpy.ndarray): lower end of the band of a new
            measurement (the model and the noise) [m].
        predictive_high (numpy.ndarray): its upper end [m].
        status (numpy.ndarray): 0 where every draw stops the drop, else 1 + the
            index of the first failed check in `jaxpen.model.MESSAGES` (its
            depths are then NaN).
        extrapolated (numpy.ndarray): bool, the drop lies outside the fitted
            data's range (as `FitResult.predict`).
        level (float): the bands' fraction of the draws, in (0, 1).
        warnings (tuple[str, ...]): what the reader must know.
    """

    depth: np.ndarray
    low: np.ndarray
    high: np.ndarray
    predictive_low: np.ndarray
    predictive_high: np.ndarray
    status: np.ndarray
    extrapolated: np.ndarray
    level: float
    warnings: tuple = ()


@partial(jax.jit, static_argnames=("law", "decay", "n_groups", "method"))
def _depths(values, x, gidx, law, decay, n_groups, method):
    """Model depths [m] and status (M, n) of drops x at each of M parameter vectors."""
    def one(v):
        out = _model(v[:n_groups], v[n_groups:2 * n_groups], v[2 * n_groups:], x, gidx, law, decay, method)
        return out.depth, out.status

    return jax.vmap(one)(values)


def _all_natural(fit, z):
    """Every parameter's natural value (..., P) at internal draws z (..., K): the
    fixed ones the fit's."""
    layout = fit.layout
    theta = np.broadcast_to(layout.to_internal(fit.values), z.shape[:-1] + (layout.size,)).copy()
    theta[..., layout.free] = z[..., :-1]
    return layout.to_natural(theta)


def predict(post, data=None, *, level=0.95, max_draws=1000, seed=0):
    """`Posterior.predict` of the `Posterior` post (its arguments, returns and raises);
    its warnings go to the caller of `Posterior.predict`."""
    check_x64("jaxpen.Posterior.predict")
    fit = post.fit
    x, gidx, ds = inputs(fit, data)
    if is_traced(x):
        raise TypeError("Posterior.predict takes concrete columns (it summarises draws); for a "
                        "differentiable prediction use FitResult.predict or FitResult.model")
    shape = np.shape(gidx)
    layout = fit.layout
    flat_i = np.linspace(0, post.chains * post.draws - 1, min(max_draws, post.chains * post.draws)).astype(int)
    z = post.internal.reshape(-1, post.internal.shape[-1])[flat_i]
    values = _all_natural(fit, z)
    n = int(np.prod(shape))
    xs = pad({**{k: np.ravel(np.asarray(v, float)) for k, v in x.items()}, "group": np.ravel(gidx)},
             max(SMALL, bucket(n)))
    gi = xs.pop("group")
    depth, status = (np.asarray(a)[:, :n] for a in _depths(
        jax.device_put(values), jax.device_put(xs), jax.device_put(gi), law=fit.problem.law, decay=layout.decay,
        n_groups=layout.n_groups, method="ode" if layout.decay else "exact"))
    bad = status != 0
    first = np.where(bad.any(axis=0), status[np.argmax(bad, axis=0), np.arange(n)], 0)
    log_d = np.log(np.where(bad, np.nan, depth))
    rel = float(np.median(fit.problem.rel)) if fit.weighted else 1.0
    noise = np.exp(z[:, -1])
    eps = np.random.default_rng(seed).standard_normal(log_d.shape)
    q = [(1 - level) / 2, 0.5, (1 + level) / 2]
    with warnings.catch_warnings():  # all-NaN columns of drops that do not stop: NaN, said below
        warnings.simplefilter("ignore", RuntimeWarning)
        lo, med, hi = np.exp(np.nanquantile(log_d, q, axis=0))
        p_lo, _, p_hi = np.exp(np.nanquantile(log_d + noise[:, None] * rel * eps, q, axis=0))
    cut = bad.any(axis=0)
    notes = []
    if cut.any():
        from .._si.api import MESSAGES

        codes = sorted(set(first[cut].tolist()))
        notes.append(f"{int(cut.sum())} of {n} drops do not stop under some posterior draws "
                     f"({'; '.join(MESSAGES[c - 1] for c in codes)}): their depths are NaN (status != 0)")
        for arr in (lo, med, hi, p_lo, p_hi):
            arr[cut] = np.nan
    ext = np.asarray(extrapolated(fit, x, gidx))
    if ext.any():
        notes.append(f"{int(ext.sum())} of {ext.size} drops lie outside the fitted data's range in (H~0, nu) "
                     "(extrapolated): the model is extrapolated there, and its band does not say whether "
                     "the model still holds")
    for note in notes:
        warnings.warn(note, UserWarning, stacklevel=3)
    r = lambda v: np.reshape(v, shape)
    return PosteriorPrediction(r(med), r(lo), r(hi), r(p_lo), r(p_hi), r(first), ext, float(level), tuple(notes))
