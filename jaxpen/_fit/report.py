"""The plain-text report of a `FitResult`."""

import math
from statistics import NormalDist

import numpy as np

from .._files.frames import dataframe
from .._files.html import block, number
from .force_law import force_law_lines

OBJECTIVE_TEXT = {
    "depths": "one log-depth residual per drop (the exact joint likelihood of every delta0 and "
              "delta/delta0 point)",
    "ratios": "spinning drops as log(delta/delta0) ratios treated as independent (the paper's framing; "
              "it ignores the error a shared reference passes to all its ratios)",
}


def num(x, fmt="{:.5g}"):
    """A number for a table: "-" for None or non-finite."""
    return "-" if x is None or not math.isfinite(x) else fmt.format(x)


def _table(res):
    w = max(len(n) for n in res.names) + 2
    lines = [f"  {'parameter':<{w}}{'value':>12}{'stderr':>12}{'rel. err':>10}"]
    for p in res.params.values():
        if not p.vary:
            tail = f"{'fixed' if p.name in res.fixed else 'not fitted':>13}"
        elif p.stderr is None:
            tail = f"{'undetermined':>13}"
        else:
            rel = 100 * abs(p.stderr / p.value) if p.value else math.nan
            tail = f"{num(p.stderr):>12}{num(rel, '{:.3g}%' if rel < 1e4 else '>1e4%'):>10}"
        lines.append(f"  {p.name:<{w}}{num(p.value):>12}{tail}")
    return lines


def _correlation(res):
    names = [p.name for p in res.params.values() if p.vary]
    idx = [res.names.index(n) for n in names]
    if len(idx) < 2:
        return []
    w = max(len(n) for n in names) + 2
    lines = ["  correlation:", "  " + " " * w + "".join(f"{n:>{w}}" for n in names)]
    for i, n in zip(idx, names):
        lines.append(f"  {n:<{w}}" + "".join(f"{num(res.correlation[i, j], '{:+.3f}'):>{w}}" for j in idx))
    return lines


def _stats(res):
    its = ", ".join(f"{k} {v}" for k, v in res.iterations.items())
    how = ("standard errors scaled up by the Birge ratio max(1, sqrt(reduced chi^2)), never down"
           if res.method == "joint" and res.weighted else "standard errors from the residual variance"
           if res.method == "joint"
           else "standard errors of each step: Kv, Kz0 from step 1, C from the chi = C nu regression")
    if res.weighted:
        scale = [f"  chi^2 = {num(res.loss)}   reduced chi^2 = {num(res.reduced_chi2)}   ({how})"]
    elif res.method != "joint":
        scale = [f"  residual scatter = {num(100 * res.residual_scatter, '{:.3g}')} % RMS (relative; {how})"]
    else:
        scale = [f"  residual scatter = {num(100 * res.residual_scatter, '{:.3g}')} % RMS (relative; no sigma column, "
                 "so chi^2 has no scale and the standard errors come from the residual variance)"]
    return scale + [
        f"  AIC = {num(res.aic)}   BIC = {num(res.bic)}   points = {res.n_points}   fitted parameters = {res.n_params}",
        f"  converged = {res.converged}   identified = {res.identified}   iterations: {its}"
        f"   |grad loss| = {res.grad_norm:.2e}",
    ]


def _bootstrap_table(boot, result):
    """The report's bootstrap section beside `result`'s Gauss-Newton errors (lines)."""
    lines = [f"Bootstrap: {boot.B} resampled data sets ({boot.scheme}), refitted in vmapped "
             f"blocks in {boot.seconds:.2f} s; {int(boot.converged.sum())} converged",
             f"  {'parameter':<18}{'value':>11}{'GN stderr':>12}{'2.5 %':>12}{'97.5 %':>12}{'boot. sd':>11}"]
    for i, name in enumerate(boot.names):
        if name not in boot.fixed:
            p = result.params[name]
            lines.append(f"  {name:<18}{num(p.value):>11}{num(p.stderr):>12}{num(boot.low[i]):>12}"
                         f"{num(boot.high[i]):>12}{num(boot.sd[i]):>11}")
    return lines


def _intervals(res):
    """The report's profile-likelihood section (lines), beside the Wald intervals."""
    if not res.profiles:
        return []
    method = {p.method for p in res.profiles.values()}
    how = ("loss rise <= S^2 chi2_1(level), S the Birge ratio" if method == {"chi2"}
           else "loss rise <= s^2 F(level; 1, n - k), s^2 = loss / (n - k)")
    lines = ["", f"Profile-likelihood intervals ({how}; * an end open up to the parameter's bound)",
             f"  {'parameter':<18}{'level':>7}{'low':>12}{'high':>12}{'value +- z stderr':>26}"]
    z = lambda lv: NormalDist().inv_cdf(0.5 * (1 + lv))
    for (name, lv), p in sorted(res.profiles.items(), key=lambda kv: (res.names.index(kv[0][0]), kv[0][1])):
        se = res.params[name].stderr
        wald = "-" if se is None else f"[{num(p.value - z(lv) * se)}, {num(p.value + z(lv) * se)}]"
        lines.append(f"  {name:<18}{100 * lv:>6.3g}%{num(p.interval.low) + ('*' if p.interval.open_low else ''):>12}"
                     f"{num(p.interval.high) + ('*' if p.interval.open_high else ''):>12}{wald:>26}")
    return lines


def report(res, *, baseline=None, bootstrap=None, timing=None):
    """The readable report of a `FitResult` (a string); see `FitResult.report`."""
    ds = res.data
    counts = ", ".join(f"{g}: {int(np.sum(ds.group == g))}" for g in res.groups)
    n_ref = int(np.sum(res.problem.has_ref))
    title = {"joint": "Joint fit (optax L-BFGS, then Levenberg-Marquardt polish; forward-mode Jacobians)",
             "stepwise": "Stepwise fit (the paper's procedure: Kv, Kz0 on omega = 0; chi per drop; "
                         "C from chi = C nu)"}
    out = [
        f"jaxpen fit of {ds.path}",
        f"  {ds.n} drops in {len(res.groups)} group(s) ({counts}); spin law: {res.spin_law}"
        + (" with spin decay" if res.decay else ""),
        f"  {ds.n - n_ref} drops without and {n_ref} spinning drops with an omega = 0 reference; "
        + ("weighted by sigma" if res.weighted else "unweighted (no sigma column)"),
        f"  objective: {res.objective}: {OBJECTIVE_TEXT[res.objective]}",
        "",
        title[res.method], *_table(res), *_correlation(res), *_stats(res), *_intervals(res),
        "", *force_law_lines(res),
    ]
    if baseline is not None:
        out += ["", title[baseline.method], *_table(baseline), *_stats(baseline), "",
                f"{res.method} against {baseline.method}, on the same objective:",
                f"  loss {num(res.loss)} ({res.method}) vs {num(baseline.loss)} ({baseline.method})"
                + ("" if not math.isfinite(baseline.loss) else f": ratio {res.loss / baseline.loss:.3f}")]
    if bootstrap is not None:
        out += ["", *_bootstrap_table(bootstrap, res)]
    # the baseline's own warnings (those of the data are the fit's too), the profiles' and the bootstrap's
    notes = list(res.warnings) + ([f"{baseline.method}: {w}" for w in baseline.warnings if w not in res.warnings]
                                  if baseline else [])
    notes += [f"profile of {name}: {w}" for (name, _), p in res.profiles.items() for w in p.warnings]
    notes += [f"bootstrap: {w}" for w in (bootstrap.warnings if bootstrap is not None else ())]
    out += ["", "Warnings:"] + ([f"  - {w}" for w in notes] or ["  none"])
    excluded = list(res.excluded) + (list(baseline.excluded) if baseline else [])
    out += ["", "Excluded rows:"] + ([f"  - {row}: {why}" for row, why in excluded]
                                     or ["  none (every row is in the fit)"])
    if timing:
        out += ["", "Time: " + ", ".join(f"{k} {v:.2f} s" for k, v in timing.items())]
    return "\n".join(out)


def _profile_ends(fit):
    """{level: each parameter's profile `Interval` at it, or None}, for the levels of
    the profiles computed so far, in increasing order."""
    profiles = fit.profiles
    return {q: [None if (p := profiles.get((n, q))) is None else p.interval for n in fit.names]
            for q in sorted({level for _, level in profiles})}


def html(fit):
    """`FitResult._repr_html_`: the parameters' table, the statistics, the warnings,
    the report folded."""
    intervals = _profile_ends(fit)
    header = ["parameter", "value", "stderr", "rel. err"] + [f"{100 * q:.3g}% profile interval" for q in intervals]
    rows = []
    for k, (name, v, se, free) in enumerate(zip(fit.names, fit.values, fit.stderr, fit.vary)):
        rel = abs(se / v) if free and v != 0 and se == se else None
        row = [name, number(v), number(se) if free else "fixed", "-" if rel is None else f"{100 * rel:.3g}%"]
        row += ["-" if (i := ends[k]) is None else f"[{number(i.low)}, {number(i.high)}]"
                for ends in intervals.values()]
        rows.append(row)
    notes = [f"chi^2 = {fit.loss:.5g}, reduced chi^2 = {number(fit.reduced_chi2, '{:.4g}')}, "
             f"AIC = {number(fit.aic, '{:.5g}')}, BIC = {number(fit.bic, '{:.5g}')}; {fit.n_points} points, "
             f"{fit.n_params} fitted parameters; converged = {fit.converged}, identified = {fit.identified}"]
    title = (f"{type(fit).__name__} of {fit.data.path}: {fit.data.n} drops, spin law {fit.spin_law}"
             + (" with decay" if fit.decay else "") + f", objective {fit.objective}")
    return block(title, header, rows, notes=notes, warnings=fit.warnings, text=fit.report())


def frame(fit):
    """`FitResult.to_dataframe`: the parameters' table as a DataFrame."""
    cols = {"value": fit.values, "stderr": np.where(fit.vary, fit.stderr, np.nan), "fitted": np.array(fit.vary)}
    for q, ends in _profile_ends(fit).items():
        cols[f"low_{q:g}"] = [np.nan if i is None else i.low for i in ends]
        cols[f"high_{q:g}"] = [np.nan if i is None else i.high for i in ends]
    return dataframe(cols, index=list(fit.names))
