"""Experiment planning: the drops to run next, chosen by the Fisher information of
the model's depths.

A drop x measured with relative depth noise s (log delta ~ Normal(log delta(x; p), s^2))
adds u u^T to the information matrix F of the parameters, with
u = d log delta(x) / d log p / s: one forward-mode row of the ODE's Jacobian. The
criteria (`criteria`: D-, A-, C- and T-optimal) say which F is best.

The drops are picked from a grid of candidates (`limits.Limits`: every sphere x
log-spaced heights x evenly spaced spins): greedily, one at a time, then (for the
information criteria) by Fedorov exchange passes that swap a chosen drop for a
better candidate until no swap helps. Repeats of a drop are allowed. A candidate is
valid when |chi(nu)| <= chi_margin and the ODE found its stop; only valid drops are
chosen. Information from existing data (a `FitResult`) enters F as the exact
depth likelihood of those drops at the fitted values, with the fit's noise scale.
"""

import math
import warnings
from collections.abc import Mapping
from dataclasses import replace

import jax.numpy as jnp
import numpy as np

from .._data.drops import Dataset
from .._fit.predict import extrapolated
from .._fit.result import FitResult
from .._inference.params import Layout
from .._inference.stats import noise_scale
from .._physics.precision import check_x64
from .._physics.scaling import spin_ratio
from .._physics.spin import get_spin_law
from .criteria import AOptimal, COptimal, DOptimal, TOptimal, _Information, check_criterion
from .fisher import COLUMNS, covariance, information
from .limits import Limits, bed_of
from .plan_result import Plan


def _knowledge(knowledge, *, spin_law, noise, group):
    """(layout, values (P,), law, group, existing Dataset or None, existing
    per-drop log-depth sd or None, noise of a new drop). The layout's free
    parameters are those planned for: all but the fit's fixed ones."""
    if isinstance(knowledge, FitResult):
        res = knowledge
        group = res.layout.pick_group(group, "plan")
        rc2 = noise_scale(res.loss, res.n_points, res.n_params, res.weighted)  # as the fit's stderr scale
        if not (np.isfinite(rc2) and rc2 > 0):
            raise ValueError("plan: the fit has no residual degree of freedom, so no noise scale; pass noise=")
        problem = res.problem
        sd_old = problem.rel * math.sqrt(rc2)  # a drop's log-depth sd as the fit's stderr assume it
        if noise is None:
            noise = float(np.median(problem.rel)) * math.sqrt(rc2)
        return (replace(res.layout, spin_free=True), np.asarray(res.values, float), get_spin_law(res.spin_law),
                group, res.data, sd_old, float(noise))
    if not callable(getattr(knowledge, "keys", None)):
        raise TypeError(f"plan: knowledge must be a FitResult or a mapping of parameter values, "
                        f"got {type(knowledge).__name__}")
    law = get_spin_law(spin_law)
    group = "plan" if group is None else str(group)
    layout = Layout.for_law((group,), law, "tau" in knowledge, 1.0)
    names = layout.names
    given = {Layout.name(k, group): v for k, v in knowledge.items()}
    if set(given) != set(names):
        raise ValueError(f"plan: the {law.name} law needs values of {['Kv', 'Kz0', *law.params]} (and tau for "
                         f"spin decay); got {sorted(knowledge)}")
    values = np.array([float(given[n]) for n in names])
    for n, v in zip(names, values):
        if not math.isfinite(v) or (v <= 0 and Layout.parse(n)[1] is not None) or v < 0:
            raise ValueError(f"plan: {n} = {v:g} is not a valid value (Kv, Kz0 > 0; spin parameters >= 0)")
    if noise is None:
        raise ValueError("plan: give noise=, the relative noise of a measured depth (e.g. 0.02), when planning "
                         "from parameter values rather than a fit")
    return layout, values, law, group, None, None, float(noise)


def plan(knowledge: "FitResult | Mapping[str, float]", n: int, limits: Limits, *,
         criterion: DOptimal | AOptimal | COptimal | TOptimal = DOptimal(),  # noqa: B008 (frozen, so shared safely)
         noise: float | None = None, group: str | None = None, spin_law: str = "linear",
         extrapolate: bool = False) -> Plan:
    """Choose n drops within the apparatus limits that teach the most about the
    parameters, by the Fisher information of the model's log depths.

    Args:
        knowledge: a `FitResult` (its values, and its data as information already
            held), or a mapping of parameter values {"Kv": [1], "Kz0": [1], the
            spin law's parameters, and "tau" [s] for spin decay}, with `noise`.
        n: the number of drops to plan (>= 1); a drop may be chosen more than once.
        limits: the `Limits`: spheres, drop heights [m], spins [rad/s], the bed
            (default on a fit: the bed of `group`), the validity margin on chi,
            the candidate grid and the bed's depth (default on a fit of data with
            a ``bed_depth`` column: the shallowest of `group`'s).
        criterion: `DOptimal()` (the default), `AOptimal()`,
            `COptimal(parameter, keep)` or `TOptimal(against)`.
        noise: relative noise s [1] of a measured depth (default on a fit: the
            median of the fit's, at its residual scale).
        group: the bed's group label (needed when the fit has several; default
            "plan" when planning from values).
        spin_law: the spin law of a values mapping (a fit names its own).
        extrapolate: on a fit, candidates outside its data's range in (H~0, nu)
            (the rule of `FitResult.predict`) are left out unless this is True;
            then the plan flags each such drop (drops["extrapolated"]) and warns.

    Returns:
        A `Plan`: the drops, and each parameter's predicted stderr before and after.

    Raises:
        TypeError: `knowledge` is neither a `FitResult` nor a mapping, `limits` is
            not a `Limits`, or `criterion` is not one of the four criteria.
        ValueError: a bad n or noise; values missing or out of range; no bed; a
            `COptimal` parameter not planned for; a `TOptimal` rival that is the
            law planned for; no valid candidate within the limits (or, on a fit,
            none within its data's range).
    """
    check_x64("jaxpen.plan")
    if not isinstance(limits, Limits):
        raise TypeError(f"plan: limits must be a jaxpen.Limits(spheres=, h=, omega=, ...), got {limits!r}")
    check_criterion(criterion)
    layout, values, law, group, existing, sd_old, noise = _knowledge(
        knowledge, spin_law=spin_law, noise=noise, group=group)
    names, free, decay = layout.names, layout.free, layout.decay
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"plan: n must be an integer >= 1 (the number of drops), got {n!r}")
    n = int(n)
    if not (math.isfinite(noise) and noise > 0):
        raise ValueError(f"plan: noise = {noise!r} must be a positive relative error (e.g. 0.02)")
    planned = tuple(nm for nm, f in zip(names, free) if f)
    criterion = criterion._resolve(planned, group, law)
    if limits.bed is None:
        limits = limits._replace(bed=bed_of(existing, group))
    floor = None if existing is None else existing.columns.get("bed_depth")
    if limits.bed_depth is None and floor is not None:  # the fitted data's bed: its shallowest floor
        limits = limits._replace(bed_depth=float(floor[existing.group == group].min()))

    cand = limits.candidates(group)
    m = cand["h"].shape[0]
    truth = dict(zip(names, values))
    nu = spin_ratio(cand["omega"], cand["d"], cand["h"], cand["g"])
    chi = np.abs(np.asarray(law.chi(jnp.asarray(nu), {p: truth[p] for p in law.params})))
    ok = chi <= limits.chi_margin  # screened before the ODE: a drop with |chi| >= 1 would run to its step budget
    if not ok.any():
        raise ValueError(f"plan: no valid drop within the limits: |chi(nu)| > {limits.chi_margin:g} for every "
                         f"candidate (nu from {nu.min():.3g} to {nu.max():.3g}); lower omega or raise h")
    cand = {k: v[ok] for k, v in cand.items()}
    fitted = knowledge if isinstance(knowledge, FitResult) else None
    outside = (extrapolated(fitted, cand, np.searchsorted(fitted.groups, cand["group"].astype(str)))
               if fitted is not None else np.zeros(cand["h"].size, bool))
    if not extrapolate:
        if outside.all():
            raise ValueError("plan: every valid candidate lies outside the fitted data's range in (H~0, nu); "
                             "narrow h and omega to the data's, or pass extrapolate=True (--extrapolate)")
        cand, outside = {k: v[~outside] for k, v in cand.items()}, outside[~outside]
    cols, depth, F0, U, valid, scale = information(layout, values, law, existing, sd_old, cand, noise)
    if not valid.any():
        raise ValueError("plan: no valid drop within the limits: the ODE found no stop for any candidate")
    n_old = len(depth) - len(valid)
    if limits.bed_depth is not None:
        valid = valid & (depth[n_old:] < limits.bed_depth)
        if not valid.any():
            raise ValueError(f"plan: no valid drop within the limits: every candidate's model depth reaches the "
                             f"floor (bed_depth = {limits.bed_depth:g} m); lower h, or plan with lighter or smaller "
                             "spheres")
    keep_rows = np.concatenate([np.ones(n_old, bool), valid])
    cols = {k: v[keep_rows] for k, v in cols.items()}
    depth, U = depth[keep_rows], U[valid]
    fixed = {nm: float(v) for nm, v, f in zip(names, values, free) if not f}
    design, stat = criterion._choose(_Information(
        F0=F0, U=U, n=n, planned=planned, truth=truth, fixed=fixed, decay=decay, cols=cols,
        log_depth=np.log(depth), n_old=n_old, sd_old=sd_old, noise=noise))
    F = F0 + U[design].T @ U[design]
    before = np.sqrt(np.diag(covariance(F0))) * scale if n_old else np.full(len(planned), math.nan)
    after = np.sqrt(np.diag(covariance(F))) * scale

    idx = n_old + np.array(sorted(design, key=lambda j: tuple(cols[k][n_old + j] for k in ("d", "rho", "h", "omega"))))
    drops = {k: cols[k][idx] for k in COLUMNS}
    drops["group"] = np.asarray(drops["group"], dtype=str)
    drops["delta_pred"] = depth[idx]
    drops["nu"] = spin_ratio(drops["omega"], drops["d"], drops["h"], drops["g"])
    drops["chi"] = np.asarray(law.chi(jnp.asarray(drops["nu"]), {p: truth[p] for p in law.params}))
    drops["extrapolated"] = outside[valid][idx - n_old]
    if drops["extrapolated"].any():
        warnings.warn(f"plan: {int(drops['extrapolated'].sum())} of {n} planned drops lie outside the fitted "
                      "data's range in (H~0, nu), where the model is extrapolated", UserWarning, stacklevel=2)
    return Plan(criterion=criterion, spin_law=law.name, decay=decay, group=group, names=planned,
                values=values[free], fixed=fixed, noise=noise, drops=drops, stderr_before=before,
                stderr_after=after, discrimination=stat, existing=existing, limits=limits, n_candidates=m,
                n_valid=int(valid.sum()), candidates={k: v[n_old:] for k, v in cols.items()})


def predicted_stderr(knowledge: "FitResult | Mapping[str, float]", drops: Mapping, *, noise: float | None = None,
                     group: str | None = None, spin_law: str = "linear") -> dict[str, float | None]:
    """Predicted standard errors of the parameters once the drops `drops` are
    measured and added to the knowledge: the same Fisher information as `plan`'s,
    for drops of one's own choosing.

    Args:
        knowledge: a `FitResult` and its data, or parameter values as for `plan`.
        drops: data-format columns without delta: "d" [m], "rho" [kg/m^3],
            "rho_g" [kg/m^3], "phi" [1], "h" [m], "omega" [rad/s] and optionally
            "g" [m/s^2] (e.g. `Plan.columns`); other columns are ignored.
        noise: relative noise s [1] of a measured depth (default on a fit: the
            median of the fit's, at its residual scale).
        group: the group the drops belong to (needed when the fit has several;
            default "plan" when planning from values).
        spin_law: the spin law of a values mapping.

    Returns:
        {name: stderr [natural units]} of each parameter planned for (all but a
        fit's fixed ones); None for an undetermined parameter.

    Raises:
        TypeError: `knowledge` is neither a `FitResult` nor a mapping.
        ValueError: bad columns or values, or a drop the model cannot predict (no
            stopping depth), named by its row.
    """
    check_x64("jaxpen.predicted_stderr")
    layout, values, law, group, existing, sd_old, noise = _knowledge(
        knowledge, spin_law=spin_law, noise=noise, group=group)
    ds = Dataset.from_columns({k: v for k, v in drops.items() if k in COLUMNS}, name="drops", measured=False)
    new = {k: (np.full(ds.n, group, dtype=object) if k == "group" else ds.columns[k]) for k in COLUMNS}
    _, _, F0, U, valid, scale = information(layout, values, law, existing, sd_old, new, noise)
    if not valid.all():
        raise ValueError(f"predicted_stderr: {ds.row_label(int(np.flatnonzero(~valid)[0]))}: the model has no "
                         f"stopping depth for this drop ({int((~valid).sum())} of {ds.n})")
    se = np.sqrt(np.diag(covariance(F0 + U.T @ U))) * scale
    return {str(nm): (float(s) if np.isfinite(s) else None) for nm, s in zip(np.asarray(layout.names)[layout.free], se)}
