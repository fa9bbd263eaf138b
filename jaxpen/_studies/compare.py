"""Model comparison: every spin law, with and without spin decay, on one data set."""

import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .._data.drops import configuration_keys
from .._files.io import atomic_open
from .._fit.fitting import DataLike, as_dataset, fit_problem
from .._fit.predict import spin_values
from .._inference.objective import Evaluator, prepare, shared_law
from .._physics.precision import check_x64
from .._physics.scaling import impact_speed
from .._physics.spin import SPIN_LAWS
from .._runtime.batching import SMALL
from .._runtime.progress import bar
from .._si.api import penetration
from .baselines import baseline_rows


def _folds(problem, folds, seed):
    """(N,) the fold of each drop, -1 for those in every training set: the omega = 0
    references of the ratio drops (a held-out ratio needs its reference, and a group
    whose only omega = 0 drop were held out would leave its Kv, Kz0 undetermined)."""
    is_ref = problem.is_ref
    fold = np.full(problem.ds.n, -1)
    fold[~is_ref] = np.random.default_rng(seed).permutation(int((~is_ref).sum())) % folds
    return fold


def _cv_error(result, folds, seed):
    """k-fold cross-validated prediction error: RMS of the weighted residuals of
    each fold's drops under the fit to the other folds (warm-started at `result`,
    Levenberg-Marquardt only)."""
    problem = result.problem
    n = problem.ds.n
    fold = _folds(problem, folds, seed)
    start = {p.name: p.value for p in result.params.values() if p.vary}
    held = np.empty(n)
    for f in range(folds):
        part = fit_problem(problem, start=start, fix=result.fixed, rows=(fold != f).astype(float), lbfgs=False)
        r = Evaluator(problem, np.ones(n), np.ones(len(part.names), bool))(part.layout.to_internal(part.values)).r
        held[fold == f] = r[fold == f]
    return math.sqrt(np.mean(held[fold >= 0] ** 2))


@dataclass(frozen=True)
class Comparison:
    """Every spin law, with and without decay, fitted to one data set (`compare`).

    Attributes:
        rows: one dict per model (model, k, loss, reduced_chi2, aic, delta_aic, bic,
            cv_rmse: the k-fold cross-validated RMS weighted residual, converged,
            parameters, warnings); the losses, residuals and parameters are
            dimensionless.
        fits: {model: `FitResult`}.
        folds: k, the number of cross-validation folds.
        fixed: the parameters held fixed ({name: value}).
        warnings: what the reader must know of the ranking: the models tied at the
            lowest AIC (`tied`), named together, when there are several.
        baselines: the published closed-form laws (`jaxpen._studies.baselines`:
            the paper's power law, Uehara et al.'s), a row each as in `rows`, their
            dAIC to the lowest of the ODE's; not ranked among the models, whose
            `best` they never are. Empty under the "ratios" objective.
    """

    rows: list
    fits: dict
    folds: int
    fixed: dict
    warnings: tuple = ()
    baselines: list = field(default_factory=list)

    @property
    def best(self):
        """The `FitResult` with the lowest AIC (the first of those tied with it, if
        any: see `warnings`)."""
        return self.fits[min(self.rows, key=lambda r: r["aic"])["model"]]

    def __str__(self):
        ds = next(iter(self.fits.values())).data
        fixed = f"; fixed: {', '.join(f'{k} = {v:g}' for k, v in self.fixed.items())}" if self.fixed else ""
        laws = ["", "Published laws (closed forms in h, fitted to the same depths; dAIC to the lowest above):",
                table(self.baselines, self.folds)] if self.baselines else []
        return "\n".join([f"Model comparison on {ds.path} ({ds.n} drops){fixed}", "", table(self.rows, self.folds),
                          *laws, "", _verdict(self.rows, self.baselines)])

    def __repr__(self):
        best = min(self.rows, key=lambda r: r["aic"])
        return (f"<Comparison of {len(self.rows)} models ({self.folds}-fold CV): lowest AIC {best['model']} "
                f"({best['aic']:.1f}), {len(self.warnings)} warnings>")

    def _repr_html_(self):
        """A notebook's view: each model's AIC, its difference to the best, BIC,
        reduced chi^2 and cross-validated RMS residual, the warnings and the full
        report folded."""
        from .._files.html import block, number

        rows = [[r["model"] + tag, str(r["k"]), number(r["aic"], "{:.1f}"), number(r["delta_aic"], "{:.1f}"),
                 number(r["bic"], "{:.1f}"), number(r["reduced_chi2"], "{:.3g}"), number(r["cv_rmse"], "{:.4g}"),
                 str(r["converged"])]
                for part, tag in ((self.rows, ""), (self.baselines, " (published law)")) for r in part]
        header = ["model", "k", "AIC", "dAIC", "BIC", "reduced chi^2", f"{self.folds}-fold CV RMS", "converged"]
        return block("Model comparison", header, rows, notes=[_verdict(self.rows, self.baselines)],
                     warnings=self.warnings, text=str(self))

    def to_json(self, path):
        """Write `rows`, then `baselines` (each with "baseline": true), to `path` as
        JSON (atomically).

        Args:
            path (str | os.PathLike): the file to write.
        """
        with atomic_open(path) as f:
            json.dump(self.rows + [r | {"baseline": True} for r in self.baselines], f, indent=2)

    def figure(self, titles=False):
        """delta/delta0 against nu: the data and every model.

        Args:
            titles (bool): a title on every panel (its configuration) and on the figure,
                else the configuration is a note in the panel.

        Returns:
            figure (matplotlib.figure.Figure): the figure.
        """
        return figure(self.fits, titles=titles)


def compare(data: "DataLike", *, fix: Mapping[str, float] | None = None, folds: int = 5, seed: int = 0,
            objective: str = "depths", search: str = "auto", progress: bool = True) -> "Comparison":
    """Fit every spin law of `SPIN_LAWS`, with and without decay, to one data set and
    rank them by AIC, with a k-fold cross-validated prediction error.

    Models tied at the lowest AIC (dAIC < 2, `tied`) are named together in the
    result's `warnings` and its printout, which then names no winner.

    Args:
        data: a `Dataset`, a CSV path or a mapping of columns (SI units).
        fix: {name: value} held fixed in every model, as for `fit`
            (dimensionless), e.g. {"Kv[dem]": 0.68}.
        folds: k, the number of cross-validation folds.
        seed: seeds the random assignment of the drops to the folds.
        objective: "depths" or "ratios", as for `fit`.
        search: the model the L-BFGS search runs on, as for `fit`.
        progress: a progress bar of the fits (each model's and its folds'), shown
            once the work has run a second; False: none.

    Returns:
        The `Comparison`.

    Raises:
        PrecisionError: when JAX's float64 mode is off.
        TypeError: when data is not a `Dataset`, a CSV path or a mapping.
        ValueError: for bad data (`DataError`), a fixed name that a model lacks
            (fixing chi_max or tau fails on the linear law without decay) or
            outside its range, or an unknown objective or search.
    """
    check_x64("jaxpen.compare")
    ds = as_dataset(data)
    fix = dict(fix or {})
    rows, fits = [], {}
    with bar(2 * len(SPIN_LAWS) * (1 + folds), "jaxpen.compare", progress) as shown:
        for law, decay in itertools.product(SPIN_LAWS, (False, True)):
            name = law + (" + decay" if decay else "")
            # Start from the nested model's optimum (linear inside the others, each
            # law inside its decay variant), with Levenberg-Marquardt alone: the same
            # optimum in far fewer kernel calls. Not converged so, it is fitted again
            # with L-BFGS first (from a generic start, LM alone can miss the optimum
            # of a law with decay), and the lower loss kept.
            problem = prepare(ds, law, decay, objective)
            inner = fits.get(law if decay else "linear")
            start = None if inner is None else {p.name: p.value for p in inner.params.values() if p.vary}
            res = fit_problem(problem, start=start, fix=fix, lbfgs=inner is None, search=search)
            if not res.converged and inner is not None:
                res = min(res, fit_problem(problem, start=start, fix=fix, search=search), key=lambda r: r.loss)
            fits[name] = res
            shown.update(1)
            cv = _cv_error(res, folds, seed)
            shown.update(folds)
            rows.append({"model": name, "k": res.n_params, "loss": res.loss, "reduced_chi2": res.reduced_chi2,
                         "aic": res.aic, "bic": res.bic, "cv_rmse": cv,
                         "converged": res.converged, "parameters": dict(zip(res.names, map(float, res.values))),
                         "warnings": list(res.warnings)})
    best = min(r["aic"] for r in rows)
    for r in rows:
        r["delta_aic"] = r["aic"] - best
    tie = tied(rows)
    problem = next(iter(fits.values())).problem
    laws = baseline_rows(problem, folds, _folds(problem, folds, seed), best) if objective == "depths" else []
    return Comparison(rows, fits, folds, fix, warnings=(_tie_text(tie),) if len(tie) > 1 else (), baselines=laws)


# Models within 2 AIC units of the lowest are tied: their relative likelihood
# exp(-dAIC / 2) is above exp(-1) = 0.37, "substantial support" (Burnham & Anderson,
# Model Selection and Multimodel Inference, 2002, sec. 2.6); for two models of
# equal k, a chi^2 difference below 2.
TIE_AIC = 2.0


def _nested(small, big):
    """Whether model `small` is a special case of model `big` (names as in the
    rows): a law inside its decay variant, and the linear law inside every law (its
    limit C nu / chi_max -> 0)."""
    def law(m):
        return m.removesuffix(" + decay")

    return small != big and law(small) in (law(big), "linear") and (big.endswith("decay") or
                                                                    not small.endswith("decay"))


def tied(rows):
    """The rows tied at the lowest AIC, the lowest first: those with delta_aic <
    `TIE_AIC`, except the models the best one is a special case of (`_nested`): they
    add parameters, and a dAIC below 2 there only says that what the parameters add
    is not supported (Arnold, J. Wildl. Manage. 74, 1175, 2010), as the decay
    variant of a law whose decay the data do not show scores exactly 2."""
    best = min(rows, key=lambda r: r["aic"])
    return sorted((r for r in rows if r["aic"] - best["aic"] < TIE_AIC and not _nested(best["model"], r["model"])),
                  key=lambda r: r["aic"])


def _tie_text(tie):
    names = [f"{r['model']} ({r['k']} parameters)" for r in tie]
    return (f"tied: {', '.join(names[:-1])} and {names[-1]} lie within {TIE_AIC:g} AIC units of each other "
            f"(dAIC up to {tie[-1]['delta_aic']:.2f}): the data do not choose between them")


def table(rows, folds):
    head = (f"{'model':<22}{'k':>3}{'loss':>11}{'chi2_red':>10}{'AIC':>11}{'dAIC':>10}{'BIC':>11}"
            f"{f'CV-RMS({folds}-fold)':>16}  converged")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['model']:<22}{r['k']:>3}{r['loss']:>11.2f}{r['reduced_chi2']:>10.3f}{r['aic']:>11.2f}"
                     f"{r['delta_aic']:>10.2f}{r['bic']:>11.2f}{r['cv_rmse']:>16.3f}  {r['converged']}")
    return "\n".join(lines)


def _verdict(rows, baselines=()):
    lin = next(r for r in rows if r["model"] == "linear")
    tie = tied(rows)
    best = tie[0]
    if len(tie) > 1:
        head, it = f"Tied at the lowest AIC: {_tie_text(tie).removeprefix('tied: ')}; no single winner", "the lowest"
    else:
        head, it = f"Lowest AIC: {best['model']} ({best['k']} parameters)", "it"
    text = [f"{head}; the linear law is {lin['delta_aic']:.1f} AIC units above {it} (reduced chi^2 "
            f"{lin['reduced_chi2']:.2f} against {best['reduced_chi2']:.2f})."]
    for w in lin["warnings"]:
        if "edge of its allowed range" in w:
            text.append(f"linear: {w}")
    if baselines:
        behind = ", ".join(f"{r['model']} {r['delta_aic']:+.1f}" for r in baselines)
        text.append(f"The published laws, fitted to the same depths, lie behind it by AIC: {behind}.")
    return "\n".join(text)


MAX_PANELS = 12  # configurations drawn by `figure` (those with the most spinning drops)


def figure(fits, *, titles=False):
    """delta/delta0 against nu: one panel per spinning configuration (sphere,
    height, bed), its own drops and every model's curve for it; titles: as for
    `Comparison.figure`."""
    import matplotlib

    from .._files.style import STYLE, color, new_figure, notes, outside_legend

    problem0 = next(iter(fits.values())).problem
    ds = problem0.ds
    c = ds.columns
    keys = configuration_keys(ds)
    ratio = np.exp(np.log(c["delta"]) - problem0.log_ref)
    err = ratio * problem0.log_ratio_sigma if problem0.weighted else None
    configs = sorted(np.unique(keys[problem0.has_ref]), key=lambda k: -np.sum((keys == k) & problem0.has_ref))
    shown = configs[:MAX_PANELS]
    laws = list(dict.fromkeys(fit.spin_law for fit in fits.values()))  # a colour per law, dashed with decay
    ncols = min(len(shown), 4) or 1
    nrows = -(-len(shown) // ncols) or 1
    with matplotlib.rc_context(STYLE):
        fig, axes = new_figure(nrows, ncols, figsize=(3.3 * ncols, 2.8 * nrows + 0.6), squeeze=False)
        for ax in axes.flat[len(shown):]:
            ax.set_visible(False)
        for ax, k in zip(axes.flat, shown):
            rows = (keys == k) & problem0.has_ref
            i0 = np.flatnonzero(rows)[0]
            ax.errorbar(problem0.nu[rows], ratio[rows], yerr=None if err is None else err[rows], fmt="o", ms=3.5,
                        mfc="none", color="k", lw=0.7, capsize=1.5, zorder=3, label="data")
            # SMALL points: penetration's smaller compiled block; and the laws as
            # data (shared_law): two compiled programs (closed form, decay ODE), not six
            nu = np.linspace(0.0, problem0.nu[rows].max() * 1.05, SMALL)
            omega = nu * impact_speed(c["h"][i0], c["g"][i0]) / c["d"][i0]
            for name, fit in fits.items():
                spin, tau = spin_values(fit)
                law, spin = shared_law(fit.problem.law, spin)
                Kv, Kz0 = fit.layout.group_values(fit.values, ds.group[i0])
                out = penetration(c["d"][i0], c["rho"][i0], c["rho_g"][i0], c["phi"][i0], c["h"][i0], omega,
                                  g=c["g"][i0], Kv=Kv, Kz0=Kz0, spin_law=law, tau=tau,
                                  method="ode" if fit.decay else "exact", check=False, **spin)
                d = np.where(np.asarray(out.status) == 0, np.asarray(out.depth), np.nan)
                # a law's decay fit often ends at its constant-spin curve (tau -> infinity):
                # drawn dashed and thin over the base law's wide, light line, both show
                col = color(laws.index(fit.spin_law))
                ax.plot(nu, d / d[0], color=col, ls=(0, (3, 2)) if fit.decay else "-", lw=1.1 if fit.decay else 3.0,
                        alpha=1.0 if fit.decay else 0.45, zorder=2.2 if fit.decay else 2.1,
                        label=f"{name} (AIC {fit.aic:.1f})")
            ax.axhline(1.0, color="0.7", lw=0.6)
            ax.set_xlim(left=0)
        for ax in axes.flat[:len(shown)]:  # each panel its own scales, so each its labels
            ax.set_xlabel(r"spin parameter $\nu = \omega_i d / v_i$")
            ax.set_ylabel(r"depth ratio $\delta / \delta_0$")
        if titles:
            fig.suptitle(r"Depth ratio $\delta/\delta_0$ against $\nu$ per spinning configuration: the data and "
                         "every model fitted to all of them", fontsize=9)
        texts = []
        for ax, k in zip(axes.flat, shown):
            i0 = np.flatnonzero((keys == k) & problem0.has_ref)[0]
            texts.append((ax, f"{ds.group[i0]}: $d$ = {1e3 * c['d'][i0]:.3g} mm, $h$ = {1e3 * c['h'][i0]:.3g} mm"))
        if titles:
            for ax, text in texts:
                ax.set_title(text, fontsize=8)
        elif texts:  # in a corner of each panel clear of the data
            notes(texts, size=7)
        handles = axes.flat[0].get_legend_handles_labels()[0]
        more = f"; {len(configs) - len(shown)} more configurations not drawn" if len(configs) > len(shown) else ""
        outside_legend(fig, handles, fontsize=7,
                       title=f"spinning configurations with the most drops{more}" if more else None)
    return fig
