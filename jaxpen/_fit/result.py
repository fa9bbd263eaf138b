"""The results of a fit: `FitResult`, what every fit holds, and its two kinds,
`JointFit` (from `jaxpen.fit`) and `StepwiseFit` (from `jaxpen.fit_stepwise`).

A result holds what was fitted (data, parameter layout, objective) and what came
out, as records (estimates, statistics, the optimiser's account, the per-drop
arrays). The report, the figures, fit.json and prediction read any result; the
refits (bootstrap, profiles, the posterior) are the joint fit's.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, ClassVar

from .._data.drops import Dataset
from .._files.io import READERS, atomic_open, json_safe, read_json
from .._files.outdir import run_note
from .._inference.objective import prepare
from .._inference.params import Layout
from .._physics.precision import check_x64
from .fit_file import FORMAT, read_fit, written
from .force_law import ForceLaw, force_law
from .records import ChiPoints, Convergence, Estimates, Param, PerDrop, Statistics, view
from .report import frame, html, report

if TYPE_CHECKING:  # the types of the signatures, for readers and the API page
    from pathlib import Path

    import jax
    import pandas
    from jax.typing import ArrayLike
    from matplotlib.figure import Figure

    from .._inference.priors import Prior
    from .bootstrap import Bootstrap
    from .posterior import Posterior
    from .predict import Prediction
    from .profile import Interval, Profile


@dataclass(frozen=True, eq=False)
class FitResult:
    """What every fit of jaxpen holds: the base of `JointFit` and `StepwiseFit`.

    The records' fields read as attributes of the result as well (`res.values` is
    `res.estimates.values`, `res.loss` is `res.statistics.loss`, `res.predicted`
    is `res.per_drop.predicted`), as do the layout's (`names`, `groups`,
    `spin_law`, `decay`, `fixed`, `vary`).

    Attributes:
        objective: "depths" (one log-depth residual per drop) or "ratios"
            (spinning drops as log(delta/delta0) ratios).
        layout: the `Layout` of the parameters: their names, groups, bounds, what
            was fixed, and the internal scale of the fit.
        data: the `Dataset` fitted.
        estimates: the `Estimates`: values, standard errors, covariance and
            correlations of the parameters.
        statistics: the `Statistics`: loss, counts, reduced chi^2, AIC, BIC and
            whether every parameter is identified.
        convergence: the optimiser's `Convergence`.
        per_drop: the `PerDrop` residuals, predicted depths [m] and their
            standard errors [m].
        warnings: what a careful reader should know about this fit (the data's
            own warnings first).
        excluded: (row label, reason) of each row the method could not use.
        method: "joint" or "stepwise" (a class attribute).
    """

    method: ClassVar[str]
    objective: str
    layout: Layout
    data: Dataset
    estimates: Estimates
    statistics: Statistics
    convergence: Convergence
    per_drop: PerDrop
    warnings: tuple = ()
    excluded: tuple = ()

    values = view("estimates", "values")
    stderr = view("estimates", "stderr")
    covariance = view("estimates", "covariance")
    correlation = view("estimates", "correlation")
    loss = view("statistics", "loss")
    n_points = view("statistics", "n_points")
    n_params = view("statistics", "n_params")
    reduced_chi2 = view("statistics", "reduced_chi2")
    residual_scatter = view("statistics", "residual_scatter")
    aic = view("statistics", "aic")
    bic = view("statistics", "bic")
    identified = view("statistics", "identified")
    converged = view("convergence", "converged")
    iterations = view("convergence", "iterations")
    grad_norm = view("convergence", "grad_norm")
    residuals = view("per_drop", "residuals")
    predicted = view("per_drop", "predicted")
    predicted_stderr = view("per_drop", "predicted_stderr")
    names = property(lambda self: self.layout.names, doc="The parameters' names, in fit order.")
    groups = property(lambda self: list(self.layout.groups), doc="The groups' labels.")
    spin_law = property(lambda self: self.layout.law, doc="The spin law's name.")
    decay = property(lambda self: self.layout.decay, doc="Whether spin decay (tau) was fitted.")
    fixed = property(lambda self: dict(self.layout.fixed), doc="{name: value} held constant.")
    vary = property(lambda self: tuple(map(bool, self.layout.free)),
                    doc="Whether each parameter was fitted (not fixed, and not a spin parameter of data without spin).")

    def __post_init__(self):
        if type(self) is FitResult:
            raise TypeError("FitResult is what every fit holds; build a JointFit or a StepwiseFit")

    @property
    def params(self) -> dict:
        """{name: `Param`} in fit order, e.g. "Kv[lab]", "Kz0[lab]", "C"."""
        return {n: Param(n, float(v), float(s) if math.isfinite(s) else None, bool(f))
                for n, v, s, f in zip(self.names, self.values, self.stderr, self.vary)}

    weighted = property(lambda self: self.data.columns["sigma"] is not None,
                        doc="Whether the data have a sigma column (stated errors).")

    def force_law(self) -> list[ForceLaw]:
        """Katsuragi and Durian's drag length d1 = (pi/6) (rho / (rho_g phi)) d / Kv [m] and friction stiffness
        k = Kz0 rho_g phi g d^2 [N/m] (without spin), with standard errors, of each sphere in each bed of the data."""
        return force_law(self)

    def value(self, name: str) -> float:
        """The fitted value of one parameter.

        Args:
            name: the parameter's name, e.g. "Kv[lab]" or "C".

        Returns:
            Its value (a float).

        Raises:
            KeyError: for a name that is not one of `names`.
        """
        return float(self.values[self.layout.index(name)])

    @cached_property
    def _caches(self):
        """What it computes once and keeps: "problem" (see `problem`) and "profiles" ({(name, level): `Profile`})."""
        return {"profiles": {}}

    @property
    def problem(self):
        """The data set prepared for this fit's spin law and objective: the arrays
        the fit ran on, the reference structure and the parameter layout. Rebuilt
        from `data` on demand (numpy only, cheap) and kept."""
        if "problem" not in self._caches:
            p = prepare(self.data, self.spin_law, self.decay, self.objective)
            if p.layout.names != self.names:
                raise ValueError(f"the data's parameters {p.layout.names} are not the fit's {self.names}")
            self._caches["problem"] = p
        return self._caches["problem"]

    @property
    def profiles(self) -> dict:
        """{(name, level): `Profile`} of the profiles computed so far (a
        `JointFit`'s, by `JointFit.profile` or `JointFit.conf_interval`)."""
        return dict(self._caches["profiles"])

    # ---- outputs ----------------------------------------------------------------

    def report(self, *, baseline: FitResult | None = None, bootstrap: Bootstrap | None = None,
               timing: Mapping[str, float] | None = None) -> str:
        """The readable text report, with the profile intervals computed so far.

        Args:
            baseline: another `FitResult` (e.g. the stepwise fit) shown beside this one.
            bootstrap: a `Bootstrap` of this fit, whose intervals are shown.
            timing: {stage: seconds}, printed at the end.

        Returns:
            The report (a str).
        """
        return report(self, baseline=baseline, bootstrap=bootstrap, timing=timing)

    def __str__(self):
        return self.report()

    def __repr__(self):
        vals = ", ".join(f"{n}={v:.4g}" for n, v in zip(self.names, self.values))
        return f"<{type(self).__name__} {self.objective} {self.spin_law}: {vals}; loss={self.loss:.4g}>"

    _repr_html_ = html  # a notebook's view: the parameters' table, the warnings, the report folded

    def to_dataframe(self) -> pandas.DataFrame:
        """The parameters as a `pandas.DataFrame` (pip install 'jaxpen[pandas]'): a row per name,
        columns value, stderr (NaN where fixed), fitted, and low_<level>, high_<level> (e.g. low_0.95) per profile."""
        return frame(self)

    def figures(self, baseline: FitResult | None = None, *, titles: bool = False) -> dict[str, Figure]:
        """The fit's figures: the paper's Figs. 3-6 redrawn for these data, and the residuals.

        Args:
            baseline: the `StepwiseFit`, whose per-drop chi Fig. 5 shows.
            titles: give every axes a title; without (the default, for a paper,
                whose captions say what a figure shows) what a reader needs is in
                the axis labels, legends and short notes in the axes.

        Returns:
            {file name: matplotlib `Figure`}.
        """
        from .plots import make_figures

        return make_figures(self, baseline, titles=titles)

    def save_figures(self, outdir: str | os.PathLike, *, baseline: FitResult | None = None, dpi: float = 200,
                     formats: Sequence[str] = ("png",), titles: bool = False) -> list[Path]:
        """Write every figure of `figures` into a folder.

        Args:
            outdir: the folder (created).
            baseline: as for `figures`.
            dpi: the resolution of raster formats [dots per inch].
            formats: any of "png", "pdf", "svg".
            titles: as for `figures`.

        Returns:
            The paths written.
        """
        from .._files.style import save

        return save(self.figures(baseline=baseline, titles=titles), outdir, dpi=dpi, formats=formats)

    # ---- prediction -------------------------------------------------------------

    def predict(self, data: Dataset | str | os.PathLike | Mapping | None = None) -> Prediction:
        """Depths [m] and delta-method standard errors [m] of drops under this fit.

        Concrete input is validated like a data file. Traced input (under
        `jax.jit`, `jax.vmap`, `jax.grad`, `jax.jacfwd`, `jax.jacrev`) is not, and
        a bad drop raises through `equinox.error_if`; the depth and its stderr are
        then differentiable in every input column (the stderr through the closed
        form; with spin decay, whose stderr has none, its derivative is NaN).

        Args:
            data: None (the fitted drops), a `Dataset`, a CSV path, or a mapping
                with columns d [m], rho [kg/m^3], rho_g [kg/m^3], phi, h [m],
                omega [rad/s], optionally g [m/s^2] (default 9.81) and group
                (labels of this fit's groups; default the only group). Values
                broadcast numpy-style.

        Returns:
            A `Prediction`, whose `extrapolated` flags the drops outside the
                fitted data's range: within their group, a total distance
                H~0 = h~ + delta~0 outside that of the fitted drops, or a larger |nu|
                (a warning says how many, in `Prediction.warnings` and through
                `warnings.warn`).

        Raises:
            DataError: for a concrete drop out of range, naming the column and index.
            PrecisionError: where float64 has been switched off.
        """
        check_x64("jaxpen.FitResult.predict")
        from .predict import predict

        return predict(self, data)

    def model(self, d: ArrayLike, rho: ArrayLike, rho_g: ArrayLike, phi: ArrayLike, h: ArrayLike, omega: ArrayLike,
              *, g: ArrayLike = 9.81, group: str | None = None) -> jax.Array:
        """The fitted model as a pure function of the drop.

        It composes with `jax.jit`, `jax.vmap`, `jax.grad`, `jax.jacfwd` and
        `jax.jacrev` in every argument, like `jaxpen.penetration_depth`.

        Args:
            d: sphere diameter [m].
            rho: sphere density [kg/m^3].
            rho_g: grain density [kg/m^3].
            phi: packing fraction of the bed.
            h: drop height [m].
            omega: spin [rad/s].
            g: gravity [m/s^2].
            group: the group whose Kv and Kz0 apply (default the only group).

        Returns:
            The depth [m], of the broadcast shape of the arguments.

        Raises:
            PrecisionError: where float64 has been switched off.
        """
        check_x64("jaxpen.FitResult.model")
        from .predict import model

        return model(self, d, rho, rho_g, phi, h, omega, g=g, group=group)

    # ---- fit.json -----------------------------------------------------------------

    def _extra(self):
        """The "extra" section of fit.json: {name: list} of what this kind of fit adds."""
        return {}

    def to_dict(self) -> dict:
        """The fit.json layout (see README): strict JSON types, None for non-finite;
        above a few thousand drops the per-drop arrays are packed."""
        return written(self)

    def to_json(self, path: str | os.PathLike, **sections: Any) -> None:
        """Write fit.json.

        Args:
            path: the file to write (atomically: a reader never sees half of it).
            **sections: more top-level entries, e.g. stepwise=result.to_dict() or
                bootstrap=boot.to_dict() (as `jaxpen fit` writes them).
        """
        out = self.to_dict()
        out.update(json_safe(sections))
        with atomic_open(path) as f:
            json.dump(out, f, indent=1)

    @classmethod
    def from_json(cls, path: str | os.PathLike) -> FitResult:
        """The fit a `to_json` file holds, its data set included.

        A file of an output folder that its manifest does not vouch for (changed
        since, or a run that did not finish publishing) is read with a warning.

        Args:
            path: the fit.json file.

        Returns:
            A `JointFit` or `StepwiseFit`, as the file's "method" says (called on
                one of those, the file must hold that kind).

        Raises:
            ValueError: for a file that is not a complete, consistent fit.json,
                naming the file and the key.
        """
        res = cls.from_dict(read_json(path, "fit.json"), path)
        if (note := run_note(path)) is not None:
            warnings.warn(note, UserWarning, stacklevel=2)
        return res

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "<dict>") -> FitResult:
        """The fit of a `to_dict` mapping.

        Args:
            d: the mapping.
            where: the file it came from, named in errors.

        Returns:
            A `JointFit` or `StepwiseFit`, as its "method" says.

        Raises:
            ValueError: naming `where` and the key, for a mapping that is not
                complete or not consistent.
        """
        kinds = {k.method: k for k in (JointFit, StepwiseFit) if issubclass(k, cls)}
        return read_fit(kinds, d, where)


@dataclass(frozen=True, eq=False, repr=False)
class JointFit(FitResult):
    """The result of `jaxpen.fit`: every parameter fitted at once to every drop.

    Beside what every `FitResult` holds, it refits itself: `bootstrap`, `profile`,
    `conf_interval` and `sample` (the posterior).
    """

    method: ClassVar[str] = "joint"

    def bootstrap(self, B: int = 200, *, scheme: str = "parametric", seed: int = 0, progress: bool = True) -> Bootstrap:
        """Refit B resampled data sets, in vmapped blocks.

        Args:
            B: the number of resamples.
            scheme: "parametric" (new depths from the fit with the stated
                errors), "bayesian" (Dirichlet weights) or "cases" (resampling
                with replacement).
            seed: the random seed.
            progress: a progress bar of the refits (after a second's work); False: none.

        Returns:
            A `Bootstrap`: percentile intervals and the refitted values.

        Raises:
            ValueError: for an unknown scheme.
            PrecisionError: where float64 has been switched off.
        """
        check_x64("jaxpen.JointFit.bootstrap")
        from .bootstrap import bootstrap

        return bootstrap(self.problem, self, int(B), scheme=scheme, seed=seed, progress=progress)

    def sample(self, draws: int = 1000, chains: int = 4, *, priors: Mapping[str, Prior] | None = None, seed: int = 0,
               warmup: int = 1000, target_accept: float = 0.95) -> Posterior:
        """The posterior of this fit's parameters by NUTS (blackjax; the `bayes` extra).

        It samples the fit's own likelihood, its objective and weights, with the
        noise scale ("noise") a free parameter, as the fit's covariance scales by
        the residual variance. The chains are vmapped and start from the fit,
        over-dispersed by twice its standard errors; a fixed parameter stays fixed.

        Args:
            draws: draws kept per chain, after the warm-up.
            chains: the number of chains.
            priors: {name: `jaxpen.priors` distribution} replacing the defaults
                (`jaxpen.priors.default_priors`) for the named parameters, on the
                natural scale or (internal=True) the fit's internal one.
            seed: the random seed.
            warmup: steps of Stan's window adaptation (a dense mass matrix).
            target_accept: the mean acceptance rate the warm-up tunes the step
                size to, in (0, 1); the default 0.95 rather than Stan's 0.8, whose
                larger steps diverge on the curved ridge of a bounded spin law (C
                against chi_max) and so under-sample its tail.

        Returns:
            A `Posterior`, whose warnings (also given through `warnings.warn`)
                name any parameter with R-hat >= 1.01 or ESS < 400, and divergent
                transitions.

        Raises:
            PrecisionError: where float64 has been switched off.
        """
        check_x64("jaxpen.JointFit.sample")
        from .posterior import sample_fits

        post = sample_fits([self], draws=draws, chains=chains, priors=priors, seed=seed, warmup=warmup,
                           target_accept=target_accept)[0]
        for note in post.warnings:
            warnings.warn(note, UserWarning, stacklevel=2)
        return post

    def profile(self, name: str, *, level: float = 0.95) -> Profile:
        """The profile likelihood of one parameter.

        The least loss with the parameter held at each value and the other free
        parameters refitted; kept, so that the report and fit.json show it.

        Args:
            name: the parameter, e.g. "Kv[lab]".
            level: the confidence level of its interval (see `conf_interval`).

        Returns:
            A `Profile` (`.figure()` draws it).

        Raises:
            PrecisionError: where float64 has been switched off.
        """
        check_x64("jaxpen.JointFit.profile")
        from .profile import profile

        if (key := (name, float(level))) not in (cache := self._caches["profiles"]):
            cache[key] = profile(self, name, level)
        return cache[key]

    def conf_interval(self, names: Sequence[str] | None = None, *, level: float = 0.95,
                      progress: bool = True) -> dict[str, Interval]:
        """Profile-likelihood intervals of the free parameters.

        Each other free parameter is refitted along the profile. The interval is
        where the loss rises less than s^2 chi2_1(level) above its minimum with a
        sigma column, s^2 = max(1, loss / (n - k)) (the Birge ratio squared), and
        s^2 F(level; 1, n - k) without one (sigma estimated from the residuals,
        s^2 = loss / (n - k)). An end the data leave open up to the parameter's
        bound is that bound, flagged open. Unlike value +- 1.96 stderr, the
        interval follows a likelihood that is not quadratic and never leaves the
        parameter's range.

        Args:
            names: the parameters (default every free one).
            level: the confidence level.
            progress: a progress bar of the profiles (after a second's work); False: none.

        Returns:
            {name: `Interval`(low, high, open_low, open_high)}.
        """
        from .profile import intervals

        return intervals(self, [n for n, f in zip(self.names, self.vary) if f] if names is None else names, level,
                         progress)


@dataclass(frozen=True, eq=False, repr=False)
class StepwiseFit(FitResult):
    """The result of `jaxpen.fit_stepwise`, the paper's procedure.

    Its C standard error is that of the slope regression, as in the paper; its
    predicted depths have no standard errors (NaN).

    Attributes:
        chi: the `ChiPoints` of step 2: the chi each spinning drop gives, with
            its nu and group.
    """

    method: ClassVar[str] = "stepwise"
    chi: ChiPoints = field(kw_only=True)

    def _extra(self):
        return {"nu": self.chi.nu.tolist(), "chi": self.chi.chi.tolist(), "chi_group": self.chi.group.tolist()}


READERS[FORMAT] = FitResult.from_dict
