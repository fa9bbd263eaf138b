"""Model comparison: every spin law, with and without spin decay, on one data set."""

import json
import math
from pathlib import Path

import numpy as np

from . import _fit
from ._data import configuration_keys
from ._spin import SPIN_LAWS


def _cv_error(problem, fit, fixed, folds, seed):
    """k-fold cross-validated prediction error: RMS of the weighted residuals of
    each fold's drops under the fit to the other folds (warm-started at `fit`,
    Levenberg-Marquardt only)."""
    n = problem.ds.n
    # The omega = 0 references of the ratio drops stay in every training set: a
    # held-out ratio needs its reference, and a group whose only omega = 0 drop were
    # held out would leave its Kv, Kz0 undetermined.
    is_ref = problem.ref_matrix.sum(axis=0) > 0
    fold = np.full(n, -1)
    fold[~is_ref] = np.random.default_rng(seed).permutation(int((~is_ref).sum())) % folds
    G = len(problem.groups)
    start = (fit.values[:G], fit.values[G:2 * G], fit.values[2 * G:])
    held = np.empty(n)
    for f in range(folds):
        part = _fit.fit_joint(problem, start, fixed=fixed, rows=(fold != f).astype(float), lbfgs=False)
        theta = _fit.theta_of(problem, part.values)
        r = _fit._Evaluator(problem, np.ones(n), np.ones(len(theta), bool))(theta).r
        held[fold == f] = r[fold == f]
    return math.sqrt(np.mean(held[fold >= 0] ** 2))


def compare(ds, *, fixed=None, folds=5, seed=0, progress=False):
    """Fit every spin law of `SPIN_LAWS`, with and without decay, to a `Dataset`.

    Returns (rows, fits): rows are dicts with model, k, loss, reduced_chi2, aic,
    bic, cv_rmse (k-fold cross-validated RMS weighted residual), converged and
    warnings; fits maps the model name to (Problem, Fit)."""
    rows, fits = [], {}
    for law in SPIN_LAWS:
        for decay in (False, True):
            name = law + (" + decay" if decay else "")
            if progress:
                print(f"  fitting {name} and its {folds} cross-validation folds ...", flush=True)
            problem = _fit.prepare(ds, law, decay=decay)
            fit = _fit.fit_joint(problem, fixed=fixed)
            fits[name] = (problem, fit)
            rows.append({"model": name, "k": fit.n_params, "loss": fit.loss, "reduced_chi2": fit.reduced_chi2,
                         "aic": fit.aic, "bic": fit.bic, "cv_rmse": _cv_error(problem, fit, fixed, folds, seed),
                         "converged": fit.converged, "parameters": dict(zip(fit.names, map(float, fit.values))),
                         "warnings": fit.warnings})
    best = min(r["aic"] for r in rows)
    for r in rows:
        r["delta_aic"] = r["aic"] - best
    return rows, fits


def table(rows, folds):
    head = (f"{'model':<22}{'k':>3}{'loss':>10}{'chi2_red':>10}{'AIC':>10}{'dAIC':>8}{'BIC':>10}"
            f"{f'CV-RMS({folds}-fold)':>16}  converged")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['model']:<22}{r['k']:>3}{r['loss']:>10.2f}{r['reduced_chi2']:>10.3f}{r['aic']:>10.2f}"
                     f"{r['delta_aic']:>8.2f}{r['bic']:>10.2f}{r['cv_rmse']:>16.3f}  {r['converged']}")
    return "\n".join(lines)


def _verdict(rows):
    lin = next(r for r in rows if r["model"] == "linear")
    best = min(rows, key=lambda r: r["aic"])
    text = [f"Lowest AIC: {best['model']} ({best['k']} parameters); the linear law is {lin['delta_aic']:.1f} "
            f"AIC units above it (reduced chi^2 {lin['reduced_chi2']:.2f} against {best['reduced_chi2']:.2f})."]
    for w in lin["warnings"]:
        if "edge of its allowed range" in w:
            text.append(f"linear: {w}")
    return "\n".join(text)


def figure(fits, path):
    """delta/delta0 against nu: the data and every model, one panel per group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ._api import penetration

    problem0 = next(iter(fits.values()))[0]
    ds = problem0.ds
    c = ds.columns
    is_ratio = np.asarray(problem0.data.is_ratio)
    ratio = np.exp(np.asarray(problem0.data.log_meas - problem0.data.log_ref))
    keys = configuration_keys(ds)
    groups = [g for g in problem0.groups if (is_ratio & (ds.group == g)).any()]
    fig, axes = plt.subplots(1, max(len(groups), 1), figsize=(5.2 * max(len(groups), 1), 4.2),
                             layout="constrained", squeeze=False)
    for ax, g in zip(axes[0], groups):
        rows = is_ratio & (ds.group == g)
        ax.errorbar(problem0.nu[rows], ratio[rows], yerr=ratio[rows] / np.asarray(problem0.data.weight)[rows]
                    if c["sigma"] is not None else None, fmt="o", ms=4, mfc="none", color="k", lw=0.7,
                    capsize=1.5, label=f"data: {g}", zorder=3)
        # the configuration of this group with the widest nu range
        k = max(np.unique(keys[rows]), key=lambda k: problem0.nu[(keys == k) & rows].max())
        i0 = np.flatnonzero((keys == k) & rows)[0]
        nu = np.linspace(0.0, problem0.nu[rows].max() * 1.05, 120)
        omega = nu * np.sqrt(2 * c["g"][i0] * c["h"][i0]) / c["d"][i0]
        for j, (name, (problem, fit)) in enumerate(fits.items()):
            spin = {p: fit.value(p) for p in problem.law.params}
            if problem.decay:
                spin["tau"] = fit.value("tau")
            out = penetration(c["d"][i0], c["rho"][i0], c["rho_g"][i0], c["phi"][i0], c["h"][i0], omega,
                              g=c["g"][i0], Kv=fit.value(f"Kv[{g}]"), Kz0=fit.value(f"Kz0[{g}]"),
                              spin_law=problem.law, method="ode" if problem.decay else "exact", check=False, **spin)
            d = np.where(np.asarray(out.status) == 0, np.asarray(out.depth), np.nan)
            ax.plot(nu, d / d[0], color=f"C{j // 2}", ls="--" if problem.decay else "-", lw=1.3,
                    label=f"{name} (AIC {fit.aic:.1f})")
        ax.axhline(1.0, color="0.7", lw=0.6)
        ax.set_xlabel(r"spin parameter $\nu = \omega_i d / v_i$ (dimensionless)")
        ax.set_ylabel(r"depth ratio $\delta/\delta_0$ (dimensionless)")
        ax.set_title(f"{g}: h = {1e3 * c['h'][i0]:.3g} mm, d = {1e3 * c['d'][i0]:.3g} mm")
        ax.set_xlim(left=0)
        ax.legend(fontsize=7, loc="upper left")
    fig.savefig(path, dpi=200)
    plt.close(fig)
    return str(path)


def run(ds, out, *, fixed=None, folds=5, figures=True):
    """The `jaxpen compare` command: fit, print, and write compare.json, compare.txt
    and compare_laws.png into `out`."""
    rows, fits = compare(ds, fixed=fixed, folds=folds, progress=True)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    text = "\n".join([f"Model comparison on {ds.path} ({ds.n} drops)"
                      + (f"; fixed: {', '.join(f'{k} = {v:g}' for k, v in fixed.items())}" if fixed else ""),
                      "", table(rows, folds), "", _verdict(rows)])
    (out / "compare.txt").write_text(text + "\n")
    with open(out / "compare.json", "w") as f:
        json.dump([{k: v for k, v in r.items()} for r in rows], f, indent=2)
    paths = [figure(fits, out / "compare_laws.png")] if figures else []
    print(text)
    print(f"\nwrote {out / 'compare.txt'}, {out / 'compare.json'}" + "".join(f", {Path(p).name}" for p in paths))
    return rows
