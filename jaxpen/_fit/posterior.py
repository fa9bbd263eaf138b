"""The posterior of a fit by NUTS: `sample` and the `Posterior` it returns.

The sampler (`_inference.sample`) runs on the fit's own likelihood with a free noise
scale, from the fit's values, with the priors of `_inference.priors`. A `Posterior` holds
the draws on the internal scale and shows them on the natural one: marginal
intervals, R-hat and ESS, posterior predictive depths of new drops, a corner and
a trace figure, and posterior.json.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from .._files.io import atomic_open
from .._inference import sample as _sample
from .._inference.diagnostics import diagnose, hpd_interval
from .._inference.priors import as_arrays, resolve
from .._physics.precision import check_x64
from .._runtime import cache as _cache
from .posterior_predict import PosteriorPrediction, _all_natural

if TYPE_CHECKING:
    import arviz
    import pandas

    from .._data.drops import Dataset
    from .._inference.priors import Prior

RHAT_MAX = 1.01  # R-hat at or above this, or ESS below ESS_MIN: a warning (Vehtari et al. 2021)
ESS_MIN = 400


TARGET_ACCEPT = 0.95  # the default: on the curved ridges of the bounded spin laws 0.8 (Stan's) leaves divergences


def _check_counts(draws, chains, warmup, target_accept):
    for name, v, least in (("draws", draws, 4), ("chains", chains, 1), ("warmup", warmup, 50)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < least:
            raise ValueError(f"sample: {name} must be an integer >= {least}, got {v!r}")
    if isinstance(target_accept, bool) or not isinstance(target_accept, (float, int)) or not 0 < target_accept < 1:
        raise ValueError(f"sample: target_accept must be a number in (0, 1), got {target_accept!r}")


def _likelihood(fit):
    """The static arguments of a fit's likelihood (`_inference.sample`)."""
    return dict(law=fit.problem.law, n_groups=fit.layout.n_groups, decay=fit.layout.decay,
                method="ode" if fit.layout.decay else "exact")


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


def _natural(fit, z):
    """Natural values (..., K) of internal draws z (..., K) of a fit's posterior."""
    return np.concatenate([_all_natural(fit, z)[..., fit.layout.free], np.exp(z[..., -1:])], axis=-1)


def sample_fits(fits, *, draws: int = 1000, chains: int = 4,
                priors: Mapping[str, Prior] | None = None, seed: int = 0, warmup: int = 1000,
                target_accept: float = TARGET_ACCEPT) -> list[Posterior]:
    """The posteriors of joint fits of one design, by NUTS in one batch.

    The fits share their parameters, fixed values, objective and number of drops
    (replicas of a simulation study); their len(fits) x chains chains run as one
    compiled, vmapped batch. Unlike `JointFit.sample`, it does not pass the
    posteriors' warnings to `warnings.warn`: each `Posterior` keeps its own.

    Args:
        fits (Iterable[JointFit]): joint fits (results of `jaxpen.fit`), at least one.
        draws (int): as for `JointFit.sample`.
        chains (int): the number of chains per fit.
        priors (Mapping[str, Prior] | None): as for `JointFit.sample`, for every fit.
        seed (int): seeds the whole batch.
        warmup (int): as for `JointFit.sample`.
        target_accept (float): as for `JointFit.sample`.

    Returns:
        posteriors (list[Posterior]): one per fit, in order.

    Raises:
        PrecisionError: where float64 has been switched off.
        ValueError: for no fits, a fit that is not a joint fit, fits of different
            designs, a refused prior (as `log_posterior` raises it), or draws,
            chains, warmup or target_accept out of range.
    """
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
    static = dict(**_likelihood(first), warmup=warmup, draws=draws, target_accept=float(target_accept))
    args = (keys, *(jnp.asarray(np.array(a)) for a in (z0, z_fit, scale)), _sample.stack(targets))
    # through the export cache (the command line's): a warm process does not trace it. Its
    # compiled program is not kept: jaxlib 0.10.2 crashes running the deserialised one
    out = _sample.as_numpy(_cache.call("posterior sampler", _sample.run, static, args, tuple, keep_compiled=False))
    seconds = time.perf_counter() - t0
    posteriors = []
    for i, f in enumerate(fits):
        pos, steps, divergent, accept, depth, energy, step_size = (o[i] for o in out)
        info = {"steps": steps, "divergent": divergent, "acceptance": accept, "tree_depth": depth,
                "energy": energy, "step_size": step_size,
                "warmup": int(warmup), "target_accept": float(target_accept), "seed": int(seed),
                "seconds": seconds / len(fits)}
        posteriors.append(Posterior(f, tuple(pri), pos, pri, info))
    return posteriors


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
            steps), "divergent", "acceptance", "tree_depth", "energy" (the
            Hamiltonian's, for the energy diagnostics); per chain "step_size"; "warmup",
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

    def median(self, name: str) -> float:
        """The posterior median of `name`, over every chain's draws.

        Args:
            name (str): a sampled parameter (one of `names`).

        Returns:
            median (float): on the parameter's natural scale (dimensionless).

        Raises:
            ValueError: when name is not a sampled parameter.
        """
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

    def to_dataframe(self) -> pandas.DataFrame:
        """The draws as a `pandas.DataFrame` (pip install 'jaxpen[pandas]').

        Returns:
            One row per draw, columns ``chain``, ``draw`` and each sampled
            parameter on its natural scale (dimensionless, as `samples`).
        """
        from .._files.frames import dataframe

        chain, draw = np.indices((self.chains, self.draws))
        return dataframe({"chain": chain.ravel(), "draw": draw.ravel(),
                          **{n: np.asarray(self.samples[n]).ravel() for n in self.names}})

    def to_arviz(self) -> arviz.InferenceData:
        """The draws as an `arviz.InferenceData` (arviz: pip install 'jaxpen[bayes]').

        Returns:
            ``posterior`` (each sampled parameter, (chain, draw)); ``sample_stats``
            (``diverging``, ``acceptance_rate``, ``step_size``, ``n_steps``,
            ``tree_depth``, ``energy``); per drop ``log_likelihood`` and
            ``observed_data`` of ``ln_y``, the log of the measured depth [m] (of the
            depth ratio for a ratio row), Gaussian with standard deviation noise /
            weight as in the fit; ``constant_data``, the drops' conditions in SI
            units. ``az.loo`` and ``az.compare`` rank fits of the same rows.
        """
        from .posterior_arviz import to_arviz

        return to_arviz(self, _target(self.fit, self.priors)[0], _likelihood(self.fit))

    def _repr_html_(self):
        """A notebook's view: each parameter's median, sd, 95 % interval, R-hat and
        bulk and tail ESS, the warnings and the full summary folded."""
        from .._files.html import block, number

        rows = []
        for name in self.names:
            v = self._flat(name)
            lo, hi = self.interval(name)
            rows.append([name, number(float(np.median(v))), number(float(v.std())), f"[{number(lo)}, {number(hi)}]",
                         number(self.rhat[name], "{:.3f}"), number(self.ess[name], "{:.0f}"),
                         number(self.ess_tail[name], "{:.0f}")])
        return block(f"Posterior (NUTS): {self.chains} chains x {self.draws} draws",
                     ["parameter", "median", "sd", "95% interval", "R-hat", "ESS", "tail ESS"], rows,
                     warnings=self.warnings, text=self.summary())

    # ---- predictions ----------------------------------------------------------------

    def predict(self, data: Dataset | str | os.PathLike | Mapping | None = None, *, level: float = 0.95,
                max_draws: int = 1000, seed: int = 0) -> PosteriorPrediction:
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
        from .posterior_predict import predict

        return predict(self, data, level=level, max_draws=max_draws, seed=seed)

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

    def to_dict(self) -> dict:
        """posterior.json's layout: the fit, the priors, the draws (internal and
        natural), the sampler's record, the diagnostics and the warnings.

        Returns:
            d (dict): a JSON-ready mapping ("format", "version", "names", "priors",
                "internal", "samples", "rhat", "ess", "ess_tail", "info",
                "warnings", "fit").
        """
        from .posterior_json import to_dict

        return to_dict(self)

    def to_json(self, path: str | os.PathLike) -> None:
        """Write posterior.json (`to_dict`) to `path` (atomically).

        Args:
            path (str | os.PathLike): the file to write.
        """
        with atomic_open(path) as f:
            json.dump(self.to_dict(), f)

    @classmethod
    def from_json(cls, path: str | os.PathLike) -> Posterior:
        """The `Posterior` a `to_json` file holds (its fit and data included).

        Args:
            path (str | os.PathLike): a posterior.json file.

        Returns:
            posterior (Posterior): the draws, priors and sampler's record, with
                the fit they started from.

        Raises:
            ValueError: when the file is not a readable, complete jaxpen posterior.json.
        """
        from .posterior_json import from_json

        return from_json(cls, path)
