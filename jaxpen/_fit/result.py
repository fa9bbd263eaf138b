"""The fitting library: `fit`, `fit_stepwise` and the `FitResult` they return.

A `FitResult` holds what was fitted (data, spin law, decay, objective, fixed
parameters) and what came out (values, covariance, statistics, residuals). The
report, the figures, fit.json, prediction and the bootstrap all read it; the
command line is a thin layer over it.
"""

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple

import numpy as np

from .._data.dataset import Dataset, load_csv
from .._files.io import READERS, atomic_open, json_safe, read_json
from .._inference.objective import prepare
from .._inference.optimize import minimize
from .._inference.params import PER_GROUP, Layout
from .._inference.stats import statistics
from .._physics.precision import check_x64
from .fit_file import FORMAT, VERSION, packed
from .stepwise import stepwise


class Param(NamedTuple):
    """One parameter of a fit. value: Kv, Kz0 are dimensionless, spin parameters as
    their law defines them (C, chi_max dimensionless; tau dimensionless). stderr:
    standard error, None where the parameter was not fitted or is not determined.
    vary: False for a parameter not fitted (fixed, or a spin parameter of data
    without spin)."""

    name: str
    value: float
    stderr: float | None
    vary: bool

    def __repr__(self):
        err = "not fitted" if not self.vary else ("undetermined" if self.stderr is None else f"+- {self.stderr:.3g}")
        return f"<Param {self.name} = {self.value:.6g} {err}>"


DataLike = Dataset | str | os.PathLike | Mapping  # what fit, compare and predict take as data


def as_dataset(data: DataLike, *, spin_law: str = "linear", measured: bool = True) -> Dataset:
    """A `Dataset` from a Dataset, a CSV path, or a mapping of column -> array-like."""
    if isinstance(data, Dataset):
        return data
    if isinstance(data, (str, os.PathLike)):
        return load_csv(data, spin_law=spin_law, measured=measured)
    if isinstance(data, Mapping) or hasattr(data, "keys"):
        return Dataset.from_columns(data, measured=measured)
    raise TypeError(f"data must be a Dataset, a CSV path or a mapping of columns, got {type(data).__name__}")


def _none_if_nan(x):
    return None if not math.isfinite(x) else float(x)


@dataclass(frozen=True, eq=False)
class FitResult:
    """The result of `jaxpen.fit` or `jaxpen.fit_stepwise`.

    Parameters and uncertainties:
        layout: the `Layout` of the parameters: their names, groups, bounds,
            what was fixed, and the internal scale of the fit.
        params: {name: `Param`} in fit order, e.g. "Kv[lab]", "Kz0[lab]", "C".
        names, values, stderr: the same as a tuple and arrays (P,) (stderr NaN
            where fixed or undetermined).
        covariance, correlation: (P, P) Gauss-Newton covariance of the natural
            parameters, s^2 (J^T J)^-1, and correlations; s^2 is the Birge ratio
            squared, max(1, loss / (n - k)), with a sigma column (stated errors
            are scaled up, never down) and loss / (n - k) without one
            (zero rows and columns for fixed parameters, NaN for undetermined ones).
    Fit statistics:
        loss: sum of squared weighted residuals. n_points, n_params: residuals and
        free parameters. reduced_chi2: loss / (n - k), meaningful with a sigma
        column; residual_scatter: sqrt(loss / (n - k)), the relative RMS scatter of
        the depths without one. aic, bic: from the Gaussian likelihood.
        converged: the optimiser converged (LM step below tolerance and
        |grad loss| <= 1e-6 (1 + loss)); iterations, grad_norm: how it got there.
        identified: every free parameter is determined by the data (no null
        direction of the Jacobian, more drops than free parameters); where not,
        `warnings` names the combination and those stderr are None.
    Per drop (N,): residuals (weighted), predicted depth [m], predicted_stderr [m].
    Provenance: method ("joint" or "stepwise"), objective ("depths" or "ratios"),
        spin_law, decay, fixed {name: value}, vary (P,) whether each parameter was
        fitted (not fixed, and not a spin parameter of data without spin), groups,
        data (the `Dataset`), warnings,
        excluded ((row label, reason) of rows a method could not use).
    """

    method: str
    objective: str
    layout: Layout
    data: Dataset
    values: np.ndarray
    stderr: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray
    loss: float
    n_points: int
    n_params: int
    reduced_chi2: float
    aic: float
    bic: float
    converged: bool
    identified: bool
    iterations: dict
    grad_norm: float
    residuals: np.ndarray
    predicted: np.ndarray
    predicted_stderr: np.ndarray
    warnings: tuple = ()
    excluded: tuple = ()
    extra: dict = field(default_factory=dict, repr=False)  # stepwise: per-drop chi

    # ---- views ------------------------------------------------------------------

    @property
    def params(self):
        return {n: Param(n, float(v), _none_if_nan(float(s)), bool(f))
                for n, v, s, f in zip(self.names, self.values, self.stderr, self.vary)}

    # views of the layout, under the names the fit always had
    names = property(lambda self: self.layout.names)
    groups = property(lambda self: list(self.layout.groups))
    spin_law = property(lambda self: self.layout.law)
    decay = property(lambda self: self.layout.decay)
    fixed = property(lambda self: dict(self.layout.fixed))
    vary = property(lambda self: tuple(map(bool, self.layout.free)))

    @property
    def weighted(self):
        return self.data.columns["sigma"] is not None

    @property
    def residual_scatter(self):
        return math.sqrt(self.loss / max(self.n_points - self.n_params, 1))

    def value(self, name):
        """The fitted value of one parameter (a float)."""
        return float(self.values[self.layout.index(name)])

    @cached_property
    def _caches(self):
        """What this result computes once and keeps: "problem" (see `problem`;
        the fit puts the one it ran on here) and "profiles" ({(name, level):
        `Profile`})."""
        return {"profiles": {}}

    @property
    def problem(self):
        """The data set prepared for this fit's spin law and objective: the arrays
        the fit ran on, the reference structure and the parameter layout. Rebuilt
        from `data` on demand (numpy only, cheap) and kept in `_caches`."""
        if "problem" not in self._caches:
            p = prepare(self.data, self.spin_law, self.decay, self.objective)
            if p.layout.names != self.names:
                raise ValueError(f"the data's parameters {p.layout.names} are not the fit's {self.names}")
            self._caches["problem"] = p
        return self._caches["problem"]

    # ---- outputs ----------------------------------------------------------------

    def report(self, *, baseline=None, bootstrap=None, timing=None):
        """The readable text report (a str). baseline: another `FitResult` (e.g. the
        stepwise fit) shown beside this one; bootstrap: a `Bootstrap` of this fit;
        timing: {stage: seconds}. The profile intervals computed so far (by
        `conf_interval` or `profile`) are shown beside the standard errors."""
        from .report import report

        return report(self, baseline=baseline, bootstrap=bootstrap, timing=timing)

    @property
    def profiles(self):
        """{(name, level): `Profile`} of the profiles computed so far."""
        return dict(self._caches["profiles"])

    def __str__(self):
        return self.report()

    def __repr__(self):
        vals = ", ".join(f"{n}={v:.4g}" for n, v in zip(self.names, self.values))
        return f"<FitResult {self.method}/{self.objective} {self.spin_law}: {vals}; loss={self.loss:.4g}>"

    def figures(self, baseline=None, *, titles=False):
        """The fit's figures as matplotlib `Figure` objects, {file name: Figure}:
        the paper's Figs. 3-6 redrawn for these data, and the residuals. baseline:
        the stepwise `FitResult`, whose per-drop chi Fig. 5 shows. titles: give
        every axes a title; without (the default, for a paper, whose captions say
        what a figure shows) what a reader needs is in the axis labels, legends and
        short notes in the axes."""
        from .plots import make_figures

        return make_figures(self, baseline, titles=titles)

    def save_figures(self, outdir, *, baseline=None, dpi=200, formats=("png",), titles=False):
        """Write every figure into `outdir` (created), in each of `formats`
        ("png", "pdf", "svg"); titles: as for `figures`. Returns the paths."""
        from .._files.style import save

        return save(self.figures(baseline=baseline, titles=titles), outdir, dpi=dpi, formats=formats)

    def bootstrap(self, B=200, *, scheme="parametric", seed=0):
        """Refit B resampled data sets in vmapped blocks; returns a
        `Bootstrap` (percentile intervals, refitted values). scheme: "parametric"
        (new depths from the fit with the stated errors), "bayesian" (Dirichlet
        weights) or "cases" (resampling with replacement)."""
        check_x64("jaxpen.FitResult.bootstrap")
        from .bootstrap import bootstrap

        self._joint_only("the bootstrap")
        return bootstrap(self.problem, self, int(B), scheme=scheme, seed=seed)

    def sample(self, draws=1000, chains=4, *, priors=None, seed=0, warmup=1000, target_accept=0.95):
        """The posterior of this fit's parameters by NUTS (blackjax; the `bayes`
        extra), on the fit's own likelihood: its objective and weights, with the
        noise scale ("noise") a free parameter, as the fit's covariance scales by
        the residual variance.

        draws, chains: draws kept per chain after `warmup` steps of Stan's window
        adaptation (a dense mass matrix); the chains are vmapped and start from the
        fit, over-dispersed by twice its standard errors. target_accept: the mean
        acceptance rate the warm-up tunes the step size to, in (0, 1); the default
        0.95 rather than Stan's 0.8, whose larger steps diverge on the curved
        ridge of a bounded spin law (C against chi_max) and so under-sample its
        tail. priors: {name:
        `jaxpen.priors` distribution} replacing the defaults
        (`jaxpen.priors.default_priors`) for the named parameters, on the natural
        scale or (internal=True) the fit's internal one; a fixed parameter stays
        fixed. seed: the random seed. Returns a `Posterior`, whose warnings (also
        given through `warnings.warn`) name any parameter with R-hat >= 1.01 or
        ESS < 400, and divergent transitions."""
        check_x64("jaxpen.FitResult.sample")
        import warnings

        from .posterior import sample_fits

        self._joint_only("sample")
        post = sample_fits([self], draws=draws, chains=chains, priors=priors, seed=seed, warmup=warmup,
                           target_accept=target_accept)[0]
        for note in post.warnings:
            warnings.warn(note, UserWarning, stacklevel=2)
        return post

    def profile(self, name, *, level=0.95):
        """The profile likelihood of parameter `name`: the least loss with it held
        at each value and the other free parameters refitted, and its `level`
        interval (see `conf_interval`). Returns a `Profile` (`.figure()` draws it)."""
        check_x64("jaxpen.FitResult.profile")
        from .profile import profile

        self._joint_only("profile")
        key = (name, float(level))
        cache = self._caches["profiles"]
        if key not in cache:
            cache[key] = profile(self, name, level)
        return cache[key]

    def conf_interval(self, names=None, *, level=0.95):
        """Profile-likelihood intervals {name: `Interval`(low, high, open_low,
        open_high)} of the free parameters (or of `names`), at confidence `level`.

        Each other free parameter is refitted along the profile. The interval is
        where the loss rises less than s^2 chi2_1(level) above its minimum with a
        sigma column, s^2 = max(1, loss / (n - k)) (the Birge ratio squared), and
        s^2 F(level; 1, n - k) without one (sigma estimated from the residuals,
        s^2 = loss / (n - k)). An end the
        data leave open up to the parameter's bound is that bound, flagged open.
        Unlike value +- 1.96 stderr, the interval follows a likelihood that is not
        quadratic and never leaves the parameter's range."""
        names = [n for n, f in zip(self.names, self.vary) if f] if names is None else list(names)
        return {n: self.profile(n, level=level).interval for n in names}

    def _joint_only(self, what):
        if self.method != "joint":
            raise ValueError(f"{what} refits the joint fit; call it on the result of jaxpen.fit")

    # ---- prediction -------------------------------------------------------------

    def predict(self, data=None):
        """Depths [m] and delta-method standard errors [m] of drops under this fit.

        data: None (the fitted drops), a `Dataset`, a CSV path, or a mapping with
        columns d [m], rho [kg/m^3], rho_g [kg/m^3], phi, h [m], omega [rad/s],
        optionally g [m/s^2] (default 9.81) and group (labels of this fit's groups;
        default the only group). Values broadcast numpy-style. Returns a
        `Prediction`, whose `extrapolated` flags the drops outside the fitted data's
        range: within their group, a total distance H~0 = h~ + delta~0 outside that
        of the fitted drops, or a larger |nu| (a warning says how many, in
        `Prediction.warnings` and through `warnings.warn`).

        Concrete input is validated like a data file (`DataError` naming the column
        and index). Traced input (under `jax.jit`, `jax.vmap`, `jax.grad`,
        `jax.jacfwd`, `jax.jacrev`) is not, and a bad drop raises through
        `equinox.error_if`; the depth and its stderr are then differentiable in every
        input column (the stderr through the closed form; with spin decay, whose
        stderr has none, its derivative is NaN).
        """
        check_x64("jaxpen.FitResult.predict")
        from .predict import predict

        return predict(self, data)

    def model(self, d, rho, rho_g, phi, h, omega, *, g=9.81, group=None):
        """The fitted model as a pure function: the depth [m] of drops with sphere
        diameter d [m], density rho [kg/m^3], grain density rho_g [kg/m^3], packing
        fraction phi, drop height h [m] and spin omega [rad/s] (arrays broadcast),
        at this fit's values for `group` (default the only group). It composes
        with `jax.jit`, `jax.vmap`, `jax.grad`, `jax.jacfwd` and `jax.jacrev` in
        every argument, like `jaxpen.penetration_depth`."""
        check_x64("jaxpen.FitResult.model")
        from .predict import model

        return model(self, d, rho, rho_g, phi, h, omega, g=g, group=group)

    # ---- fit.json -----------------------------------------------------------------

    def to_dict(self):
        """The fit.json layout (see README): strict JSON types, None for non-finite;
        above a few thousand drops the per-drop arrays are packed (`_fit.fit_file`)."""
        pick = lambda n: {"value": self.value(n), "stderr": self.params[n].stderr}
        name = Layout.name
        out = {
            "format": FORMAT, "version": VERSION,
            "method": self.method, "objective": self.objective, "spin_law": self.spin_law, "decay": self.decay,
            "groups": {g: {b: pick(name(b, g)) for b in PER_GROUP} for g in self.groups},
            "shared": {n: pick(n) for n in self.layout.shared},
            "fixed": dict(self.fixed), "vary": [bool(v) for v in self.vary],
            "parameters": list(self.names),
            "values": self.values.tolist(), "stderr": self.stderr.tolist(),
            "covariance": self.covariance.tolist(), "correlation": self.correlation.tolist(),
            "loss": self.loss, "n_points": self.n_points, "n_params": self.n_params,
            "reduced_chi2": self.reduced_chi2, "residual_scatter": self.residual_scatter,
            "aic": self.aic, "bic": self.bic, "converged": self.converged, "identified": self.identified,
            "iterations": sum(self.iterations.values()), "iterations_by_stage": dict(self.iterations),
            "grad_norm": self.grad_norm,
            "residuals": np.asarray(self.residuals).tolist(), "predicted": np.asarray(self.predicted).tolist(),
            "predicted_stderr": np.asarray(self.predicted_stderr).tolist(),
            "warnings": list(self.warnings),
            "intervals": [{"parameter": p.name, "level": p.level, "low": p.interval.low, "high": p.interval.high,
                           "open_low": p.interval.open_low, "open_high": p.interval.open_high,
                           "threshold": p.threshold, "method": p.method} for p in self.profiles.values()],
            "excluded": [{"row": row, "reason": why} for row, why in self.excluded],
            "extra": {k: np.asarray(v).tolist() for k, v in self.extra.items()},
        }
        per_drop = {k: np.asarray(getattr(self, k)) for k in ("residuals", "predicted", "predicted_stderr")}
        return packed(json_safe(out), self.data, per_drop)

    def to_json(self, path, **sections):
        """Write fit.json at `path`. sections: more top-level entries, e.g.
        stepwise=result.to_dict() or bootstrap=boot.to_dict() (as `jaxpen fit`)."""
        out = self.to_dict()
        out.update(json_safe(sections))
        with atomic_open(path) as f:
            json.dump(out, f, indent=1)

    @classmethod
    def from_json(cls, path):
        """The `FitResult` a `to_json` file holds (its data set included). A file
        of an output folder that its manifest does not vouch for (changed since,
        or a run that did not finish publishing) is read with a warning."""
        import warnings

        from .._files.outdir import run_note

        res = cls.from_dict(read_json(path, "fit.json"), path)
        if (note := run_note(path)) is not None:
            warnings.warn(note, UserWarning, stacklevel=2)
        return res

    @classmethod
    def from_dict(cls, d, where="<dict>"):
        """The `FitResult` of a `to_dict` mapping; ValueError naming `where` (a file)
        and the key for one that is not complete or not consistent."""
        from .fit_file import read_fit

        return read_fit(cls, d, where)


# ---- fitting ----------------------------------------------------------------------

def fit_problem(problem, *, start=None, fix=None, rows=None, lbfgs=True, search="auto", progress=False):
    """Fit every free parameter of `problem` at once; returns a `FitResult`.
    rows: optional weights (N,) of the squared residuals (0/1 for cross-validation).
    Its `warnings` begin with those of the data (`Dataset.warnings`)."""
    layout = problem.layout.with_fixed(fix)
    theta0, free = layout.start(start), layout.free
    rows = np.ones(problem.ds.n) if rows is None else np.asarray(rows, float)
    _check_determined(problem, layout, int(np.sum(rows > 0)))
    theta, its, gnorm, ok, ev = minimize(problem, theta0, rows, free, lbfgs=lbfgs, search=search, progress=progress)
    st = statistics(problem, ev, theta)
    notes = st.pop("warnings")
    if layout.fixed:
        notes.insert(0, "fixed (not fitted): " + ", ".join(f"{k} = {v:g}" for k, v in layout.fixed.items()))
    if not layout.spin_free:
        notes.insert(0, "no drop spins: the spin law's parameters are not fitted")
    notes[:0] = problem.ds.warnings  # the data's own (implausible values), first
    res = FitResult(method="joint", objective=problem.objective, layout=layout, data=problem.ds,
                    values=layout.natural(theta), converged=ok, iterations=its, grad_norm=gnorm,
                    warnings=tuple(notes), **st)
    res._caches["problem"] = problem  # the data the fit ran on, prepared
    return res


def _check_determined(problem, layout, n):
    """Refuse a fit with fewer drops than free parameters, saying which to fix."""
    free = layout.free
    k = int(free.sum())
    if n >= k:
        return
    # Kv of the groups with the fewest omega = 0 heights first, then the spin law's
    order = ([Layout.name("Kv", g) for g in sorted(layout.groups, key=problem.still_heights)] + list(layout.shared)
             + [Layout.name("Kz0", g) for g in layout.groups])
    suggest = [nm for nm in order if free[layout.index(nm)]][:k - n]
    raise ValueError(f"{n} drop(s) for {k} free parameters ({', '.join(nm for nm, f in zip(layout.names, free) if f)})"
                     f": the fit is underdetermined. Fix {k - n} of them, e.g. "
                     + " ".join(f"--fix '{nm}=VALUE'" for nm in suggest)
                     + " (fix={" + ", ".join(f"'{nm}': VALUE" for nm in suggest) + "} in Python)")


def fit(data: DataLike, *, spin_law: str = "linear", decay: bool = False, fix: Mapping[str, float] | None = None,
        start: Mapping[str, float] | None = None, objective: str = "depths", search: str = "auto",
        progress: bool = False) -> "FitResult":
    """Fit Kv, Kz0 (one pair per group) and the spin law's parameters (shared by all
    groups) jointly to every drop of a data set.

    data: a `Dataset`, a CSV path, or a mapping of columns (see `Dataset.from_columns`).
    spin_law: "linear" (chi = C nu, the paper's), "saturating" or "rational".
    decay: also fit the dimensionless torque stress tau of spin decay.
    fix: {name: value} held constant, e.g. {"Kv[dem]": 0.68}.
    start: {name: value} starting values (default: Kv = 1, Kz0 = 10, spin
        parameters mid-range), e.g. {"C": 0.05}.
    objective: "depths" (default; one log-depth residual per drop: the exact
        likelihood of every delta0 and delta/delta0 point) or "ratios" (spinning
        drops as delta/delta0 ratios treated as independent: the paper's framing).
    search: the model the L-BFGS search runs on: "auto" (default: the closed form
        where the spin is constant, else the ODE), "exact" (the closed form, the
        ODE's model to ~1e-11: cheaper per call, one more program to compile) or
        "ode" (pays in a process that fits once). The polish and every statistic
        are the ODE's whatever the search.
    progress: print the optimiser's progress.

    The optimiser is optax's L-BFGS, then a Levenberg-Marquardt polish, on the
    forward-mode Jacobian through the ODE solve. Returns a `FitResult`.
    """
    check_x64("jaxpen.fit")
    ds = as_dataset(data, spin_law=spin_law)
    return fit_problem(prepare(ds, spin_law, decay, objective), start=start, fix=fix, search=search, progress=progress)


def fit_stepwise(data: DataLike, *, fix: Mapping[str, float] | None = None, objective: str = "depths",
                 search: str = "auto") -> "FitResult":
    """The paper's stepwise procedure (linear spin law): Kv, Kz0 per group on the
    omega = 0 drops; chi for each spinning drop by a root solve of the ODE; C as the
    slope of chi = C nu through the origin. Its loss is evaluated on `objective`,
    so it compares with `fit`'s. Returns a `FitResult` with method "stepwise"
    (its C stderr is that of the slope regression, as in the paper), whose
    `warnings` begin with those of the data (`Dataset.warnings`). search: as for
    `fit`, for step 1."""
    check_x64("jaxpen.fit_stepwise")
    ds = as_dataset(data)
    problem = prepare(ds, "linear", False, objective)
    layout = problem.layout.with_fixed(fix)
    st = stepwise(problem, layout, search=search)
    res = FitResult(method="stepwise", objective=objective, layout=layout, data=ds,
                    warnings=tuple(ds.warnings) + tuple(st.pop("warnings")), excluded=tuple(st.pop("excluded")), **st)
    res._caches["problem"] = problem  # the data the fit ran on, prepared
    return res


READERS[FORMAT] = FitResult.from_dict
