"""The posterior of a fit by NUTS: `sample` and the `Posterior` it returns.

The sampler (`_inference.sample`) runs on the fit's own likelihood with a free noise
scale, from the fit's values, with the priors of `_inference.priors`. A `Posterior` holds
the draws on the internal scale and shows them on the natural one: marginal
intervals, R-hat and ESS, posterior predictive depths of new drops, a corner and
a trace figure, and posterior.json.
"""

import json
import math
import time
import warnings
from dataclasses import dataclass, field
from functools import cached_property, partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._files.io import atomic_open, check_header, json_safe, read_document, read_json
from .._inference import sample as _sample
from .._inference.diagnostics import diagnose, hpd_interval
from .._inference.objective import _model
from .._inference.priors import Prior, as_arrays, resolve
from .._physics.precision import check_x64
from .._runtime import cache as _cache
from .._runtime.batching import SMALL, bucket, is_traced, pad
from .predict import extrapolated, inputs

FORMAT = "jaxpen-posterior"
VERSION = 1
RHAT_MAX = 1.01  # R-hat at or above this, or ESS below ESS_MIN: a warning (Vehtari et al. 2021)
ESS_MIN = 400


TARGET_ACCEPT = 0.95  # the default: on the curved ridges of the bounded spin laws 0.8 (Stan's) leaves divergences


def _check_counts(draws, chains, warmup, target_accept):
    for name, v, least in (("draws", draws, 4), ("chains", chains, 1), ("warmup", warmup, 50)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < least:
            raise ValueError(f"sample: {name} must be an integer >= {least}, got {v!r}")
    if isinstance(target_accept, bool) or not isinstance(target_accept, (float, int)) or not 0 < target_accept < 1:
        raise ValueError(f"sample: target_accept must be a number in (0, 1), got {target_accept!r}")


def _target(fit, pri):
    """(Target, z at the fit (K,), sd of z (K,)) of a joint fit and its priors."""
    layout = fit.layout
    free = np.flatnonzero(layout.free)
    theta = layout.clamp(layout.to_internal(fit.values))
    slope = layout.to_natural(theta, slope=True)[1]
    dof = fit.n_points - fit.n_params
    noise = math.sqrt(fit.loss / dof) if dof > 0 and fit.loss > 0 else 1.0
    z = np.append(theta[free], math.log(noise))
    sd = np.append(np.nan_to_num(fit.stderr[free] / slope[free], nan=0.5), 1.0 / math.sqrt(2 * max(dof, 1)))
    target = _sample.Target(fit.problem.data, *jax.device_put((theta, free, *as_arrays(pri.values()))))
    return target, z, np.clip(sd, 1e-8, 1.0)


class LogPosterior(NamedTuple):
    """A fit's log posterior density, for a sampler of one's own.

    fn: z (K,) -> log density (up to a constant; -inf where the model is invalid
    or a prior is zero), a pure JAX function (jit, vmap, grad). names: the K
    coordinates' parameters; z is their internal scale (theta, then log noise).
    start: z at the fit (K,). to_natural: z (..., K) -> natural values (..., K)."""

    fn: object
    names: tuple
    start: np.ndarray
    to_natural: object


def log_posterior(fit, priors=None):
    """The `LogPosterior` that `JointFit.sample` samples (the same likelihood and
    priors), to use with another sampler."""
    check_x64("jaxpen.log_posterior")
    if fit.method != "joint":
        raise ValueError("log_posterior: the posterior uses the joint fit's likelihood; pass the result of jaxpen.fit")
    layout = fit.layout
    pri = resolve(layout, fit.weighted, priors)
    target, z, _ = _target(fit, pri)
    static = dict(law=fit.problem.law, n_groups=layout.n_groups, decay=layout.decay,
                  method="ode" if layout.decay else "exact")
    fn = lambda zz: _sample.log_density(zz, target, **static)
    return LogPosterior(fn, tuple(pri), z, lambda zz: _natural(fit, np.asarray(zz, float)))


def _all_natural(fit, z):
    """Every parameter's natural value (..., P) at internal draws z (..., K): the
    fixed ones the fit's."""
    layout = fit.layout
    theta = np.broadcast_to(layout.to_internal(fit.values), z.shape[:-1] + (layout.size,)).copy()
    theta[..., layout.free] = z[..., :-1]
    return layout.to_natural(theta)


def _natural(fit, z):
    """Natural values (..., K) of internal draws z (..., K) of a fit's posterior."""
    return np.concatenate([_all_natural(fit, z)[..., fit.layout.free], np.exp(z[..., -1:])], axis=-1)


def sample_fits(fits, *, draws=1000, chains=4, priors=None, seed=0, warmup=1000, target_accept=TARGET_ACCEPT):
    """The posteriors of joint fits of one design (the same parameters, fixed
    values, objective and number of drops: replicas of a simulation study), run
    as one compiled, vmapped batch of len(fits) x chains chains. Returns a list of
    `Posterior` (see `JointFit.sample` for the arguments; seed seeds the batch)."""
    check_x64("jaxpen.sample_fits")
    _check_counts(draws, chains, warmup, target_accept)
    fits = list(fits)
    if not fits:
        raise ValueError("sample_fits: no fits given")
    first = fits[0]
    layout = first.layout
    for f in fits:
        if f.method != "joint":
            raise ValueError("sample: the posterior uses the joint fit's likelihood; sample the result of jaxpen.fit")
        if (f.names, f.fixed, f.vary, f.data.n, f.objective) != (layout.names, first.fixed, first.vary, first.data.n,
                                                                  first.objective):
            raise ValueError("sample: the fits of one batch must share their parameters, fixed values, objective "
                             "and number of drops")
    pri = resolve(layout, first.weighted, priors)
    rng = np.random.default_rng(seed)
    targets, z_fit, scale, z0 = [], [], [], []
    for f in fits:
        target, z, sd = _target(f, pri)
        targets.append(target)
        z_fit.append(z)
        scale.append(sd)
        z0.append(_sample.starts(rng, z, sd, chains))
    keys = jax.random.split(jax.random.PRNGKey(seed), len(fits) * chains).reshape(len(fits), chains, -1)
    t0 = time.perf_counter()
    static = dict(law=first.problem.law, n_groups=layout.n_groups, decay=layout.decay,
                  method="ode" if layout.decay else "exact", warmup=warmup, draws=draws,
                  target_accept=float(target_accept))
    args = (keys, *(jnp.asarray(np.array(a)) for a in (z0, z_fit, scale)), _sample.stack(targets))
    # through the export cache (the command line's): a warm process does not trace it. Its
    # compiled program is not kept: jaxlib 0.10.2 crashes running the deserialised one
    out = _sample.as_numpy(_cache.call("posterior sampler", _sample.run, static, args, tuple, keep_compiled=False))
    seconds = time.perf_counter() - t0
    posteriors = []
    for i, f in enumerate(fits):
        pos, steps, divergent, accept, step_size = (o[i] for o in out)
        info = {"steps": steps, "divergent": divergent, "acceptance": accept, "step_size": step_size,
                "warmup": int(warmup), "target_accept": float(target_accept), "seed": int(seed),
                "seconds": seconds / len(fits)}
        posteriors.append(Posterior(f, tuple(pri), pos, pri, info))
    return posteriors


class PosteriorPrediction(NamedTuple):
    """Posterior predictive depths of a batch of drops (arrays of the batch shape).

    depth: posterior median of the model depth [m]; low, high: the equal-tailed
    credible band of the model depth [m] at `level`; predictive_low,
    predictive_high: the band of a new measurement [m] (the model and the noise);
    status: 0 where every draw stops the drop, else 1 + the index of the first
    failed check in `jaxpen.model.MESSAGES` (its depths are then NaN);
    extrapolated: the drop lies outside the fitted data's range (as
    `FitResult.predict`); level; warnings: what the reader must know."""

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


@dataclass(frozen=True, eq=False)
class Posterior:
    """The posterior of a fit's parameters by NUTS (`JointFit.sample`).

    Attributes:
        fit: the `FitResult` it started from.
        names: the sampled parameters, the fit's free ones, then "noise" (the
            standard deviation of a residual, dimensionless: in units of the stated
            errors with a sigma column, else the relative scatter of the depths).
        internal: (chains, draws, K) draws on the internal scale (theta, then log
            noise).
        priors: {name: `jaxpen.priors.Prior`}.
        info: the sampler's record: per draw (chains, draws) "steps" (leapfrog
            steps), "divergent", "acceptance"; per chain "step_size"; "warmup",
            "target_accept", "seed", "seconds" [s].
        chains (int): the number of chains.
        draws (int): the number of draws per chain.
        samples (dict): {name: (chains, draws) natural values} (dimensionless, as
            every sampled parameter).
        rhat (dict): {name: the rank-normalised split R-hat} (blackjax's).
        ess (dict): {name: the bulk effective sample size}.
        ess_tail (dict): {name: the tail effective sample size}.
        warnings (tuple): R-hat >= 1.01, a bulk or tail ESS < 400 or divergent
            transitions, named (a tuple of str).
    """

    fit: object  # the FitResult
    names: tuple
    internal: np.ndarray
    priors: dict
    info: dict = field(repr=False)

    @property
    def chains(self):
        return self.internal.shape[0]

    @property
    def draws(self):
        return self.internal.shape[1]

    @cached_property
    def samples(self):
        natural = _natural(self.fit, self.internal)
        return {n: natural[..., i] for i, n in enumerate(self.names)}

    @cached_property
    def _diagnostics(self):
        return diagnose(np.stack([self.samples[n] for n in self.names]))

    @property
    def rhat(self):
        return dict(zip(self.names, self._diagnostics[:, 0].tolist()))

    @property
    def ess(self):
        return dict(zip(self.names, self._diagnostics[:, 1].tolist()))

    @property
    def ess_tail(self):
        return dict(zip(self.names, self._diagnostics[:, 2].tolist()))

    @cached_property
    def warnings(self):
        notes = []
        bad = [f"{n} ({r:.3f})" for n, r in self.rhat.items() if not r < RHAT_MAX]
        if bad:
            notes.append(f"R-hat >= {RHAT_MAX} for {', '.join(bad)}: the chains have not mixed; sample longer "
                         "(warmup=, draws=) or use more informative priors")
        low = [f"{n} ({e:.0f})" for n, e in self.ess.items() if not e >= ESS_MIN]
        if low:
            notes.append(f"bulk effective sample size below {ESS_MIN} for {', '.join(low)}: the means and medians "
                         "are imprecise; draw more (draws=)")
        low = [f"{n} ({e:.0f})" for n, e in self.ess_tail.items() if not e >= ESS_MIN]
        if low:
            notes.append(f"tail effective sample size below {ESS_MIN} for {', '.join(low)}: the interval ends "
                         "are imprecise; draw more (draws=)")
        div = int(np.sum(self.info["divergent"]))
        if div:
            notes.append(f"{div} divergent transitions of {self.chains * self.draws}: the sampler could not "
                         "follow the posterior everywhere (a funnel or an edge), so the draws may be biased; "
                         "a higher target_accept (smaller steps), a longer warm-up (warmup=) or priors away "
                         "from the edge may help")
        return tuple(notes)

    def _flat(self, name):
        if name not in self.samples:
            raise ValueError(f"unknown parameter {name!r}; the sampled parameters are {list(self.names)}")
        return self.samples[name].ravel()

    def interval(self, name, level=0.95, *, kind="equal-tailed"):
        """The credible interval of `name` holding a fraction `level` of the draws.

        Where the posterior piles against a bound of the parameter's range (chi_max
        near 1 on data that bound it from below only) the equal-tailed interval still
        cuts its upper tail off, and so starts higher; the HPD interval runs to the
        bound, and its other end is then a one-sided limit.

        Args:
            name (str): a sampled parameter (one of `names`).
            level (float): the fraction of the draws inside, in (0, 1) (dimensionless).
            kind (str): "equal-tailed" (a fraction (1 - level) / 2 of the draws below
                and above it) or "hpd" (the highest posterior density interval: the
                shortest one, estimated from the draws).

        Returns:
            interval (tuple[float, float]): (low, high), on the parameter's natural
                scale (dimensionless).

        Raises:
            ValueError: when level is not in (0, 1), name is not a sampled
                parameter, or kind is neither "equal-tailed" nor "hpd".
        """
        if not 0 < level < 1:
            raise ValueError(f"level must lie in (0, 1), got {level!r}")
        x = self._flat(name)
        if kind == "equal-tailed":
            lo, hi = np.quantile(x, [(1 - level) / 2, (1 + level) / 2])
        elif kind == "hpd":
            lo, hi = hpd_interval(x, level)
        else:
            raise ValueError(f"kind must be 'equal-tailed' or 'hpd', got {kind!r}")
        return float(lo), float(hi)

    def median(self, name):
        return float(np.median(self._flat(name)))

    def summary(self, level=0.95):
        """The report `print` shows: each parameter's median, mean, sd, credible
        interval, R-hat and ESS beside the fit's value and stderr; the priors; the
        sampler's record; the warnings.

        Args:
            level (float): the credible intervals' fraction of the draws, in (0, 1).
        """
        from .posterior_report import summary

        return summary(self, level)

    def __str__(self):
        return self.summary()

    def __repr__(self):
        return (f"<Posterior of {', '.join(self.names)}: {self.chains} chains x {self.draws} draws, "
                f"{len(self.warnings)} warnings>")

    # ---- predictions ----------------------------------------------------------------

    def predict(self, data=None, *, level=0.95, max_draws=1000, seed=0):
        """Posterior predictive depths [m] of drops.

        The predictive band adds the noise: a residual of standard deviation noise
        on log depth (times the fitted data's median relative error sigma / delta
        with a sigma column). Drops outside the fitted range are flagged and warned
        about, as by `FitResult.predict`.

        Args:
            data (Dataset | str | Mapping | None): the drops, as `FitResult.predict`
                takes them: None for the fitted drops, a `Dataset`, a CSV path or a
                mapping of columns in SI units (d [m], rho, rho_g [kg/m^3], phi,
                h [m], omega [rad/s], g [m/s^2]).
            level (float): the bands' fraction, in (0, 1) (dimensionless).
            max_draws (int): the most draws used, spread over the chains.
            seed (int): seeds the noise of the predictive band.

        Returns:
            prediction (PosteriorPrediction): arrays of the batch shape.

        Raises:
            PrecisionError: when JAX's float64 mode is off.
            TypeError: when the columns are traced (under jit, vmap or grad).
            ValueError: for bad drops or groups, as `FitResult.predict` raises them.
        """
        check_x64("jaxpen.Posterior.predict")
        fit = self.fit
        x, gidx, ds = inputs(fit, data)
        if is_traced(x):
            raise TypeError("Posterior.predict takes concrete columns (it summarises draws); for a "
                            "differentiable prediction use FitResult.predict or FitResult.model")
        shape = np.shape(gidx)
        layout = fit.layout
        flat_i = np.linspace(0, self.chains * self.draws - 1, min(max_draws, self.chains * self.draws)).astype(int)
        z = self.internal.reshape(-1, self.internal.shape[-1])[flat_i]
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
            warnings.warn(note, UserWarning, stacklevel=2)
        r = lambda v: np.reshape(v, shape)
        return PosteriorPrediction(r(med), r(lo), r(hi), r(p_lo), r(p_hi), r(first), ext, float(level), tuple(notes))

    # ---- figures --------------------------------------------------------------------

    def figures(self):
        """{"posterior_corner": Figure, "posterior_trace": Figure} (matplotlib)."""
        from .posterior_plots import corner, trace

        return {"posterior_corner": corner(self), "posterior_trace": trace(self)}

    def save_figures(self, outdir, *, dpi=200, formats=("png",)):
        """Write the figures to `outdir` as posterior_corner.png etc.

        Args:
            outdir (str | os.PathLike): the folder (created).
            dpi (int): the figures' resolution, dots per inch.
            formats (tuple[str, ...]): the file formats, each of "png", "pdf", "svg".

        Returns:
            paths (list[str]): the paths written.

        Raises:
            ValueError: when formats is empty or names another format.
        """
        from .._files.style import save

        return save(self.figures(), outdir, dpi=dpi, formats=formats)

    # ---- posterior.json -----------------------------------------------------------------

    def to_dict(self):
        """posterior.json's layout: the fit, the priors, the draws (internal and
        natural), the sampler's record, the diagnostics and the warnings."""
        info = {k: np.asarray(v).tolist() for k, v in self.info.items()}
        return json_safe({
            "format": FORMAT, "version": VERSION, "names": list(self.names),
            "priors": {n: p.to_dict() for n, p in self.priors.items()},
            "internal": self.internal.tolist(), "samples": {n: v.tolist() for n, v in self.samples.items()},
            "rhat": self.rhat, "ess": self.ess, "ess_tail": self.ess_tail, "info": info,
            "warnings": list(self.warnings),
            "fit": self.fit.to_dict(),
        })

    def to_json(self, path):
        """Write posterior.json (`to_dict`) to `path` (atomically).

        Args:
            path (str | os.PathLike): the file to write.
        """
        with atomic_open(path) as f:
            json.dump(self.to_dict(), f)

    @classmethod
    def from_json(cls, path):
        """The `Posterior` a `to_json` file holds (its fit and data included).

        Args:
            path (str | os.PathLike): a posterior.json file.

        Raises:
            ValueError: when the file is not a readable, complete jaxpen posterior.json.
        """
        d = read_json(path, "posterior.json")
        try:
            check_header(d, FORMAT, VERSION)
            fit = read_document(d["fit"], path)
            priors = {n: Prior.from_dict(p) for n, p in d["priors"].items()}
            names = tuple(d["names"])
            if names != tuple(resolve(fit.layout, fit.weighted, priors)):
                raise ValueError(f"its parameters {list(names)} are not those its fit samples")
            internal = np.array(d["internal"], float)
            if internal.ndim != 3 or internal.shape[-1] != len(names):
                raise ValueError(f"its draws have shape {internal.shape}, not (chains, draws, {len(names)})")
            info = {k: (np.array(v) if isinstance(v, list) else v) for k, v in d["info"].items()}
            return cls(fit, names, internal, priors, info)
        except (ValueError, KeyError, TypeError) as e:
            raise ValueError(f"{path}: not a complete jaxpen posterior.json ({type(e).__name__}: {e})") from None
