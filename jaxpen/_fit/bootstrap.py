"""Bootstrap: resampled data sets refitted in vmapped blocks of one compiled shape."""

import math
import time
import warnings
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._inference import levenberg_marquardt as lm
from .._inference.levenberg_marquardt import GRAD_TOL
from .._inference.objective import _kernel
from .._inference.stats import at_edge, noise_scale
from .._runtime.batching import CHUNK, pad
from .._runtime.progress import bar

SCHEMES = ("parametric", "bayesian", "cases")
PASSES = 4  # rounds of n_iter steps for the refits not converged yet
FAILED = 0.05  # a larger fraction of refits not converged after them is warned of


class Resamples(NamedTuple):
    """B resampled data sets, as arrays (B, N): weights of the squared residuals,
    log measured depths and log measured references."""

    weights: np.ndarray
    log_meas: np.ndarray
    log_ref: np.ndarray


def resample(problem, result, B, *, seed=0, scheme="parametric"):
    """B resampled data sets (seeded).

    "parametric" (default): new measurements drawn from the fitted model,
    log delta* = log delta_model + e, e ~ N(0, (s sigma / delta)^2) with s^2 the
    noise scale the Gauss-Newton errors assume (`_inference.stats.noise_scale`: the Birge
    ratio squared max(1, reduced chi^2) with a sigma column; without one, sigma =
    delta and s is the relative scatter); the references delta0 are
    recomputed from the new omega = 0 drops, so the error a shared reference passes
    to all its ratios is resampled too. "bayesian": Rubin's Bayesian bootstrap,
    n x Dirichlet(1, ..., 1) weights on the measured drops (no drop ever leaves the
    fit). "cases": classical case resampling, counts of n draws with replacement.
    The two weighting schemes keep each reference's error fixed, so they
    understate the error of parameters set by a few shared references.
    """
    rng = np.random.default_rng(seed)
    n = problem.ds.n
    ones = np.ones((B, n))
    log_meas = np.broadcast_to(np.asarray(problem.data.log_meas), (B, n))
    log_ref = np.broadcast_to(np.asarray(problem.data.log_ref), (B, n))
    if scheme == "parametric":
        s = math.sqrt(noise_scale(result.loss, result.n_points, result.n_params, result.weighted))
        new = np.log(result.predicted) + s * problem.rel * rng.standard_normal((B, n))
        return Resamples(ones, new, problem.ref_mean(new))
    if scheme == "bayesian":
        return Resamples(n * rng.dirichlet(np.ones(n), size=B), log_meas, log_ref)
    if scheme == "cases":
        return Resamples(rng.multinomial(n, np.full(n, 1.0 / n), size=B).astype(float), log_meas, log_ref)
    raise ValueError(f"bootstrap scheme must be one of {SCHEMES}, got {scheme!r}")


# A gain the loss cannot resolve: its depths are the ODE's to ~1e-13 (relative), so
# at 1 % errors each residual carries ~1e-11 and the loss ~1e-11 of itself; this is
# a tenth of that.
LOSS_ACCURACY = 1e-12


def _refit(theta0, data, sample, law, n_groups, decay, cols, n_iter):
    """Levenberg-Marquardt (the fit's own step, `_inference.levenberg_marquardt.step`)
    from theta0 (the full-data optimum) on one resampled data set `sample`
    (weights, log_meas, log_ref), over the free columns `cols` (a static tuple),
    with a fixed number of steps so that resamples run vmapped. Each step costs one
    kernel call: the trial point's residuals and Jacobian are kept if it is taken.
    Without a line search a step is capped at 1 in theta (log parameters), and a
    column a resample leaves at 0 gets an absolute damping. Returns (theta, the
    gradient of the loss in the free columns, whether the Gauss-Newton step from
    theta would lower the loss by less than its accuracy)."""
    weights, log_meas, log_ref = sample
    data = data._replace(log_meas=log_meas, log_ref=log_ref)
    cols = jnp.asarray(cols)

    def evaluate(x):
        r, J, _, _, _ = _kernel(theta0.at[cols].set(x), data, weights, law, n_groups, decay)
        J = J[:, cols]
        return r, J, jnp.sum(r**2), 2.0 * (J.T @ r)

    step = lambda state, _: (lm.step(state, evaluate, floor=1e-12, max_step=1.0, xp=jnp)[0], None)
    state, _ = jax.lax.scan(step, lm.start(theta0[cols], evaluate, jnp), None, length=n_iter)
    A, g = state.J.T @ state.J, state.J.T @ state.r
    gain = lm.predicted(A, g, lm.solve(A, g, 1e-12, floor=1e-12, xp=jnp))[0]
    return theta0.at[cols].set(state.x), state.grad, gain <= LOSS_ACCURACY * state.f


_STATIC = ("law", "n_groups", "decay", "cols", "n_iter")
_refit_one = jax.jit(_refit, static_argnames=_STATIC)


@partial(jax.jit, static_argnames=_STATIC)
def _refit_block(theta0, data, samples, law, n_groups, decay, cols, n_iter):
    """`_refit` of a block of resamples (leading axis of theta0 and `samples`), vmapped."""
    return jax.vmap(lambda t, s: _refit(t, data, s, law, n_groups, decay, cols, n_iter))(theta0, samples)


def _refit_many(thetas, data, samples, static, shown):
    """Every resample, each from its own start (thetas (B, P)), through one
    compiled block of about CHUNK drops in all (larger vmapped solver batches run
    slower per drop on a CPU, see benchmarks/): a host loop over blocks, the last
    padded with copies of its first resample, so that any B compiles the same
    program; each block done counts on the progress bar `shown`."""
    B, n = samples[0].shape
    per = max(1, CHUNK // n)
    out = []
    for start in range(0, B, per):
        block = _refit_block(jax.device_put(pad(thetas[start:start + per], per)), data,
                             pad(tuple(a[start:start + per] for a in samples), per), **static)
        out.append([np.asarray(a) for a in block])
        shown.update(min(per, B - start))
    return tuple(np.concatenate([o[i] for o in out])[:B] for i in range(3))


class Bootstrap(NamedTuple):
    """Refits of B resampled data sets (`JointFit.bootstrap`).

    The intervals are over the converged refits alone; every parameter is on its
    natural scale (dimensionless, as Kv and Kz0).

    Attributes:
        names (tuple[str, ...]): the P parameter names.
        values (numpy.ndarray): (B, P) refitted natural parameters (NaN where a
            refit gives none).
        converged (numpy.ndarray): (B,) bool, whether each refit converged.
        low (numpy.ndarray): (P,) 2.5 percentiles of the converged refits.
        high (numpy.ndarray): (P,) 97.5 percentiles of the converged refits.
        sd (numpy.ndarray): (P,) their standard deviation.
        scheme (str): the resampling, "parametric", "bayesian" or "cases".
        seconds (float): wall time of the refits [s].
        fixed (tuple[str, ...]): the names not refitted.
        warnings (tuple[str, ...]): what the reader must know (more than 5 % of the
            refits not converged).
    """

    names: tuple
    values: np.ndarray
    converged: np.ndarray
    low: np.ndarray
    high: np.ndarray
    sd: np.ndarray
    scheme: str
    seconds: float
    fixed: tuple
    warnings: tuple = ()

    @property
    def B(self) -> int:
        """The number of resamples (converged or not)."""
        return int(self.values.shape[0])

    def to_dict(self) -> dict:
        """The bootstrap as fit.json keeps it: the percentiles and sd by name.

        Returns:
            d (dict): {"B", "scheme", "converged" (their number), "seconds" [s],
                "percentile_2.5", "percentile_97.5", "sd" ({name: float}),
                "warnings" (list of str)}.
        """
        return {"B": self.B, "scheme": self.scheme, "converged": int(np.sum(self.converged)),
                "seconds": self.seconds, "percentile_2.5": dict(zip(self.names, map(float, self.low))),
                "percentile_97.5": dict(zip(self.names, map(float, self.high))),
                "sd": dict(zip(self.names, map(float, self.sd))), "warnings": list(self.warnings)}


def bootstrap(problem, result, B, *, scheme="parametric", seed=0, n_iter=10, passes=PASSES, vmapped=True,
              progress=True):
    """Refit B resampled data sets (`resample`) starting from `result`, in
    vmapped blocks of one compiled shape (or, with vmapped=False, a Python loop
    of the same refit, for comparison), n_iter Levenberg-Marquardt steps each;
    the refits not converged then go on from where they stopped, n_iter steps at
    a time, up to `passes` rounds in all (a refit dropped as not converged biases
    the percentiles). Where more than FAILED of them still fail, a warning says so
    (`Bootstrap.warnings`, and through `warnings.warn`). With `progress`, a bar
    counts the refits (each round's). Returns a `Bootstrap`."""
    samples = tuple(np.asarray(a, float) for a in resample(problem, result, B, seed=seed, scheme=scheme))
    t0 = time.monotonic()
    layout = result.layout
    theta0 = layout.clamp(layout.to_internal(result.values))  # a refit that starts at a bound stays there
    static = dict(law=problem.law, n_groups=layout.n_groups, decay=layout.decay,
                  cols=tuple(np.flatnonzero(layout.free).tolist()), n_iter=n_iter)
    thetas = np.tile(theta0, (B, 1))
    ok = np.zeros(B, bool)
    values = np.full(thetas.shape, np.nan)
    with bar(B, "jaxpen bootstrap", progress, unit="refit") as shown:
        for round_ in range(passes):
            todo = np.flatnonzero(~ok)
            if todo.size == 0:
                break
            if round_:
                shown.total += todo.size  # the refits not converged go on
            part = tuple(a[todo] for a in samples)
            if vmapped:
                out = _refit_many(thetas[todo], problem.data, part, static, shown)
            else:
                each = [_refit_one(*jax.device_put((thetas[b], problem.data)),
                                   tuple(jax.device_put(a[i]) for a in part), **static) for i, b in enumerate(todo)]
                out = tuple(np.stack([np.asarray(o[i]) for o in each]) for i in range(3))
                shown.update(todo.size)
            thetas[todo] = out[0]
            values[todo] = layout.to_natural(out[0])
            ok[todo] = _converged(layout, result.loss, *out, values[todo])
    nan = np.full(values.shape[1], np.nan)
    low, high = (np.percentile(values[ok], q, axis=0) if ok.any() else nan for q in (2.5, 97.5))
    sd = values[ok].std(axis=0, ddof=1) if ok.sum() > 1 else nan
    notes = []
    if 1.0 - ok.mean() > FAILED:
        notes.append(f"{B - int(ok.sum())} of {B} bootstrap refits ({100 * (1 - ok.mean()):.0f} %) did not converge "
                     f"in {passes * n_iter} steps: the percentiles are over the {int(ok.sum())} converged ones alone "
                     "and may be biased; prefer the profile intervals (JointFit.conf_interval)")
        warnings.warn(notes[-1], UserWarning, stacklevel=3)
    return Bootstrap(layout.names, values, ok, low, high, sd, scheme, time.monotonic() - t0, tuple(result.fixed),
                     tuple(notes))


def _converged(layout, loss, thetas, grads, resolved, values):
    """(B,) bool: refits converged as the fit itself: its gradient tolerance, over
    the parameters not at a bound (one that runs to its bound keeps a gradient
    there), or, as the fit stops where no step lowers the loss beyond its rounding,
    where the Gauss-Newton step would gain less than the loss's accuracy (a steep
    valley keeps a gradient of a few 1e-5 there); loss: the fit's."""
    interior = ~np.array([at_edge(layout, t) for t in thetas])[:, layout.free]
    gnorm = np.linalg.norm(np.where(interior, grads, 0.0), axis=1)
    return (np.isfinite(gnorm) & ((gnorm <= GRAD_TOL * (1.0 + loss)) | np.asarray(resolved))
            & np.all(np.isfinite(values), axis=1))
