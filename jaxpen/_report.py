"""Plain-text fit report and fit.json."""

import json
import math

import numpy as np


def _num(x, fmt="{:.5g}"):
    return "-" if x is None or not math.isfinite(x) else fmt.format(x)


def _table(fit, fixed):
    w = max(len(n) for n in fit.names) + 2
    lines = [f"  {'parameter':<{w}}{'value':>12}{'stderr':>12}{'rel. err':>10}"]
    for name, v, se in zip(fit.names, fit.values, fit.stderr):
        if name in fixed:
            tail = f"{'fixed':>12}"
        else:
            tail = f"{_num(se):>12}{_num(abs(se / v) if v else math.nan, '{:.1%}'):>10}"
        lines.append(f"  {name:<{w}}{_num(v):>12}{tail}")
    return lines


def _correlation(fit, fixed):
    names = [n for n in fit.names if n not in fixed]
    idx = [fit.names.index(n) for n in names]
    if len(idx) < 2:
        return []
    w = max(len(n) for n in names) + 2
    lines = ["  correlation:", "  " + " " * w + "".join(f"{n:>{w}}" for n in names)]
    for i, n in zip(idx, names):
        lines.append(f"  {n:<{w}}" + "".join(f"{_num(fit.corr[i, j], '{:+.3f}'):>{w}}" for j in idx))
    return lines


def _stats(fit):
    its = ", ".join(f"{k} {v}" for k, v in fit.iterations.items())
    return [
        f"  loss (sum of squared weighted residuals) = {_num(fit.loss)}",
        f"  reduced chi^2 = {_num(fit.reduced_chi2)}   AIC = {_num(fit.aic)}   BIC = {_num(fit.bic)}",
        f"  points = {fit.n_points}   fitted parameters = {fit.n_params}",
        f"  converged = {fit.converged}   iterations: {its}   |grad loss| = {fit.grad_norm:.2e}",
    ]


def _bootstrap_table(fit, boot, fixed):
    ok = boot["converged"]
    lines = [f"Bootstrap: {boot['B']} resampled data sets ({boot['scheme']}), refitted as one vmapped "
             f"computation in {boot['seconds']:.2f} s; {int(ok.sum())} converged",
             f"  {'parameter':<18}{'value':>11}{'GN stderr':>12}{'2.5 %':>12}{'97.5 %':>12}{'boot. sd':>11}"]
    sd = boot["values"][ok].std(axis=0, ddof=1) if ok.sum() > 1 else np.full(len(fit.names), math.nan)
    for i, name in enumerate(fit.names):
        if name in fixed:
            continue
        lines.append(f"  {name:<18}{_num(fit.values[i]):>11}{_num(fit.stderr[i]):>12}{_num(boot['low'][i]):>12}"
                     f"{_num(boot['high'][i]):>12}{_num(sd[i]):>11}")
    return lines


def report(problem, joint, stepwise=None, *, fixed=None, timing=None, bootstrap=None):
    """The readable report printed by `jaxpen fit` (a string)."""
    fixed = fixed or {}
    ds = problem.ds
    counts = ", ".join(f"{g}: {int(np.sum(ds.group == g))}" for g in problem.groups)
    n_ratio = int(np.sum(np.asarray(problem.data.is_ratio)))
    out = [
        f"jaxpen fit of {ds.path}",
        f"  {ds.n} drops in {len(problem.groups)} group(s) ({counts}); spin law: {problem.law.name}",
        f"  residuals: {ds.n - n_ratio} log depths, {n_ratio} log ratios delta/delta0; "
        + ("weighted by sigma" if joint.weighted else "unweighted (no sigma column)"),
        "",
        "Joint fit (optax L-BFGS, then Levenberg-Marquardt polish; forward-mode Jacobians)",
        *_table(joint, fixed),
        *_correlation(joint, fixed),
        *_stats(joint),
    ]
    if stepwise is not None:
        out += ["", "Stepwise fit (the paper's procedure: Kv, Kz0 on omega = 0; chi per drop; C from chi = C nu)",
                *_table(stepwise, fixed), *_stats(stepwise), "",
                "Joint against stepwise, on the same objective:",
                f"  loss {_num(joint.loss)} (joint) vs {_num(stepwise.loss)} (stepwise)"
                + ("" if not math.isfinite(stepwise.loss) else f": ratio {joint.loss / stepwise.loss:.3f}")]
    if bootstrap is not None:
        out += ["", *_bootstrap_table(joint, bootstrap, fixed)]
    notes = joint.warnings + ([f"stepwise: {w}" for w in stepwise.warnings] if stepwise else [])
    out += ["", "Warnings:"] + ([f"  - {w}" for w in notes] or ["  none"])
    excluded = joint.excluded + (stepwise.excluded if stepwise else [])
    out += ["", "Excluded rows:"] + ([f"  - line {l}: {r}" for l, r in excluded] or ["  none (every row is in the fit)"])
    if timing:
        out += ["", "Time: " + ", ".join(f"{k} {v:.2f} s" for k, v in timing.items())]
    return "\n".join(out)


def _finite_or_none(x):
    if isinstance(x, dict):
        return {k: _finite_or_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite_or_none(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_fit_json(path, joint, stepwise=None, *, fixed=None, bootstrap=None):
    """fit.json: the joint fit, with the stepwise one under "stepwise" (non-finite
    numbers written as null, so the file is strict JSON)."""
    out = joint.to_json()
    out["fixed"] = dict(fixed or {})
    if stepwise is not None:
        out["stepwise"] = stepwise.to_json()
    if bootstrap is not None:
        out["bootstrap"] = {"B": bootstrap["B"], "scheme": bootstrap["scheme"],
                            "converged": int(np.sum(bootstrap["converged"])),
                            "percentile_2.5": dict(zip(joint.names, map(float, bootstrap["low"]))),
                            "percentile_97.5": dict(zip(joint.names, map(float, bootstrap["high"])))}
    with open(path, "w") as f:
        json.dump(_finite_or_none(out), f, indent=2)


def read_fit_json(path):
    """The dict of a fit.json written by `jaxpen fit`, checked for the keys that
    prediction needs."""
    try:
        with open(path) as f:
            d = json.load(f)
        for key in ("spin_law", "groups", "shared", "parameters", "covariance"):
            d[key]
        for g, p in d["groups"].items():
            float(p["Kv"]["value"]), float(p["Kz0"]["value"])
        return d
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path}: not a jaxpen fit.json ({type(e).__name__}: {e})") from None
