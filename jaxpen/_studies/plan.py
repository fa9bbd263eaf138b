"""Experiment planning: the drops to run next, chosen by the Fisher information of
the model's depths.

A drop x measured with relative depth noise s (log delta ~ Normal(log delta(x; p), s^2))
adds u u^T to the information matrix F of the parameters, with
u = d log delta(x) / d log p / s: one forward-mode row of the ODE's Jacobian.
Parameters are counted relatively (d log p), so every criterion is free of units:

    "D"             maximise log det F (the volume of the joint confidence region);
    "A"             minimise trace F^-1 (the sum of the squared relative errors);
    a name, "C"     minimise that parameter's variance while every other parameter's
                    stderr stays within `keep` times its stderr under the D-optimal
                    plan of the same size;
    "discriminate"  maximise the noise-weighted squared difference between the law's
                    log depths and the best fit of the law `against` to them
                    (T-optimality, Atkinson & Fedorov 1975). That sum is the expected
                    likelihood-ratio statistic, so the expected AIC difference is
                    about it minus 2 x (the difference in parameter counts).

The drops are picked from a grid of candidates (every sphere x log-spaced heights x
evenly spaced spins, within the limits): greedily, one at a time, then (for the
information criteria) by Fedorov exchange passes that swap a chosen drop for a
better candidate until no swap helps. Repeats of a drop are allowed. A candidate is
valid when |chi(nu)| <= chi_margin and the ODE found its stop; only valid drops are
chosen. Information from existing data (a `FitResult`) enters F as the exact
depth likelihood of those drops at the fitted values, with the fit's noise scale.
"""

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import jax.numpy as jnp
import numpy as np

from .._data.dataset import Dataset
from .._files.io import write_csv, write_text
from .._fit.predict import extrapolated
from .._fit.result import FitResult
from .._inference.params import Layout
from .._inference.stats import noise_scale
from .._physics.precision import check_x64
from .._physics.scaling import spin_ratio
from .._physics.spin import get_spin_law
from .._si.api import penetration
from .fisher import COLUMNS, covariance, discriminate, information, select

CRITERIA = ("D", "A", "discriminate")  # or the name of one parameter


@dataclass(frozen=True)
class Plan:
    """The result of `jaxpen.plan`: the drops to run and what they will teach.

    drops: columns (n,) "group", "d" [m], "rho" [kg/m^3], "rho_g" [kg/m^3],
        "phi" [1], "h" [m], "omega" [rad/s], "g" [m/s^2], the model's depth
        "delta_pred" [m], "nu" [1], "chi" [1] and "extrapolated" (outside the
        fitted data's range, with extrapolate=True); a repeated drop is repeated.
    names, values: the parameters planned for and their assumed values (P,);
        fixed: {name: value} of the fit's parameters held fixed (not planned for).
    stderr_before, stderr_after: (P,) predicted standard errors [natural units]
        from the existing data alone (NaN without existing data, or where
        undetermined) and with the planned drops added.
    noise: relative depth noise s assumed for a new drop.
    discrimination: for criterion "discriminate", the expected likelihood-ratio
        statistic between `spin_law` (true) and `against` on existing + planned
        drops; NaN otherwise.
    limits: the apparatus limits given; n_candidates, n_valid: the grid's size and
        how many of its drops are valid; candidates: columns of the valid ones.
    """

    criterion: str
    against: object
    spin_law: str
    decay: bool
    group: str
    names: tuple
    values: np.ndarray
    fixed: dict
    noise: float
    drops: dict
    stderr_before: np.ndarray
    stderr_after: np.ndarray
    discrimination: float
    existing: object
    limits: dict
    n_candidates: int
    n_valid: int
    candidates: dict

    @property
    def n(self):
        return int(self.drops["h"].shape[0])

    @property
    def columns(self):
        """The planned drops as data-format columns (without delta): add a "delta"
        column of measured depths [m] and pass them to `jaxpen.fit`."""
        return {k: self.drops[k] for k in COLUMNS}

    def to_csv(self, path):
        """Write the drops in the data format without delta (plus the model's depth
        delta_pred [m] and nu as information); fill in a delta column and fit it."""
        cols = list(COLUMNS) + ["delta_pred", "nu"]
        write_csv(path, cols + ["source"], ([str(self.drops["group"][i])]
                                            + [f"{float(self.drops[k][i]):.10g}" for k in cols[1:]] + ["plan"]
                                            for i in range(self.n)))

    def report(self):
        """The readable plan (a str)."""
        crit = {"D": "D-optimal (max log det F)", "A": "A-optimal (min sum of squared relative errors)",
                "discriminate": f"discriminate {self.spin_law} from {self.against}"}.get(
            self.criterion, f"min variance of {self.criterion} (others within {self.limits.get('keep')}x D-optimal)")
        out = [f"jaxpen plan: {self.n} drops in group {self.group!r}, criterion {crit}",
               f"spin law {self.spin_law}{' with spin decay' if self.decay else ''}; relative noise of a new "
               f"depth {100 * self.noise:.3g} %; {self.n_valid} of {self.n_candidates} candidates valid", ""]
        out.append(f"{'parameter':<14}{'value':>12}{'stderr now':>14}{'stderr after':>14}{'ratio':>8}")
        for nm, v, b, a in zip(self.names, self.values, self.stderr_before, self.stderr_after):
            r = a / b if np.isfinite(a) and np.isfinite(b) and b > 0 else math.nan
            out.append(f"{nm:<14}{v:>12.5g}{_num(b):>14}{_num(a):>14}{_num(r, '.3f'):>8}")
        if self.criterion == "discriminate":
            out.append(f"\nexpected likelihood-ratio statistic {self.spin_law} vs {self.against}: "
                       f"{self.discrimination:.4g}")
        out += ["", f"{'d [mm]':>8}{'rho':>8}{'h [mm]':>10}{'omega':>9}{'nu':>8}{'chi':>8}{'delta [mm]':>12}{'n':>4}"]
        keys = [tuple(float(self.drops[k][i]) for k in ("d", "rho", "h", "omega")) for i in range(self.n)]
        for k in sorted(set(keys)):
            i = keys.index(k)
            out.append(f"{1e3 * k[0]:>8.4g}{k[1]:>8.5g}{1e3 * k[2]:>10.4g}{k[3]:>9.4g}{self.drops['nu'][i]:>8.3g}"
                       f"{self.drops['chi'][i]:>8.3g}{1e3 * self.drops['delta_pred'][i]:>12.4g}{keys.count(k):>4}"
                       + ("  extrapolated" if self.drops["extrapolated"][i] else ""))
        if self.drops["extrapolated"].any():
            out.append("\nextrapolated: outside the fitted data's range in (H~0, nu), where the model is untested")
        return "\n".join(out)

    def __str__(self):
        return self.report()

    def figure(self, titles=False):
        """The chosen drops in the (H~0, nu) plane over the valid candidates and the
        data already taken in the same group (a matplotlib `Figure`, made without
        pyplot); titles: a title (the legend says the criterion either way)."""
        import matplotlib

        from .._files.style import STYLE, color, legend, marker, new_figure, plain_log_ticks

        with matplotlib.rc_context(STYLE):
            fig, ax = new_figure(figsize=(5.2, 3.8))
            values = {**self.fixed, **dict(zip(self.names, self.values))}
            K = values[Layout.name("Kv", self.group)], values[Layout.name("Kz0", self.group)]
            if self.existing is not None and (mine := self.existing.group == self.group).any():
                c = {k: v[mine] for k, v in self.existing.columns.items() if v is not None}
                H0, nu = _H0_nu(c, *K)
                ax.scatter(H0, nu, s=10, c="0.6", marker="x", lw=0.8,
                           label=f"existing data, group {self.group} ({int(mine.sum())})")
            dr, cand = self.drops, self.candidates
            H0, nu = _H0_nu(cand, *K)
            ax.scatter(H0, nu, s=3, c="0.85", marker=".", lw=0, label=f"valid candidates ({H0.size})", zorder=1)
            H0, nu = _H0_nu(dr, *K)
            spheres = sorted(set(zip(dr["d"].tolist(), dr["rho"].tolist())))
            for i, (d, rho) in enumerate(spheres):
                sel = (dr["d"] == d) & (dr["rho"] == rho)
                pts = sorted(set(zip(H0[sel].tolist(), nu[sel].tolist())))
                count = np.array([sum(1 for p in zip(H0[sel], nu[sel]) if p == q) for q in pts])
                P = np.array(pts)
                ax.scatter(P[:, 0], P[:, 1], s=18 + 14 * (count - 1), color=color(i), marker=marker(i),
                           edgecolor="k", lw=0.5, zorder=3,
                           label=rf"planned, $d$ = {1e3 * d:.3g} mm, $\rho$ = {rho:.0f} kg/m$^3$ ({int(sel.sum())})")
                for (x, y), k in zip(pts, count):
                    if k > 1:
                        ax.annotate(f"\u00d7{k}", (x, y), xytext=(5, 4), textcoords="offset points", fontsize=7)
            ax.set_xscale("log")
            plain_log_ticks(ax.xaxis)
            ax.set_xlabel(r"total distance $\tilde H_0 = \tilde h + \tilde\delta_0$")
            ax.set_ylabel(r"spin parameter $\nu = \omega d / v_i$")
            if titles:
                ax.set_title(f"{self.n} planned drops, criterion {self.criterion}")
            legend(ax, ax.get_legend_handles_labels()[0], title=f"criterion {self.criterion}", title_fontsize=8)
        return fig

    def save(self, outdir, *, dpi=200, figure=True):
        """Write plan.csv, plan.txt and (figure=True) plan.png into outdir; returns the paths."""
        from pathlib import Path

        from .._files.style import save

        out = Path(outdir)
        out.mkdir(parents=True, exist_ok=True)
        self.to_csv(out / "plan.csv")
        write_text(out / "plan.txt", self.report() + "\n")
        return [out / "plan.csv", out / "plan.txt"] + ([Path(p) for p in save({"plan.png": self.figure()}, out,
                                                                              dpi=dpi)] if figure else [])


def _num(x, fmt=".4g"):
    return format(x, fmt) if np.isfinite(x) else "-"


def _H0_nu(c, Kv, Kz0):
    """(H~0, nu) of drops given by columns c: H~0 = (h + delta0) / L with the
    closed-form delta0 (omega = 0, the ODE's model to ~1e-11)."""
    h = np.asarray(c["h"], float)
    out = penetration(c["d"], c["rho"], c["rho_g"], c["phi"], h, 0.0 * h, g=c["g"], Kv=Kv, Kz0=Kz0,
                      spin_law="linear", C=0.0, method="exact", check=False)
    nu = np.abs(spin_ratio(np.asarray(c["omega"], float), np.asarray(c["d"], float), h, np.asarray(c["g"], float)))
    return (h + np.asarray(out.depth)) / np.asarray(out.L), nu


# ---- inputs ---------------------------------------------------------------------

def _range(name, r, *, positive):
    try:
        lo, hi = (float(v) for v in r)
    except (TypeError, ValueError):
        raise ValueError(f"plan: {name} must be a (min, max) pair of numbers, got {r!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"plan: {name} = ({lo:g}, {hi:g}) must be finite")
    if lo > hi:
        raise ValueError(f"plan: {name} = ({lo:g}, {hi:g}) is an empty range (min > max)")
    if positive and lo <= 0:
        raise ValueError(f"plan: {name} = ({lo:g}, {hi:g}) must be > 0")
    if not positive and lo < 0:
        raise ValueError(f"plan: {name} = ({lo:g}, {hi:g}) must be >= 0 (the sense of rotation does not matter)")
    return lo, hi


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


def _candidates(spheres, bed, h, omega, grid, g, group):
    """Columns of the candidate grid: sphere x log-spaced h x evenly spaced omega."""
    n_h, n_w = grid
    hs = np.geomspace(*h, n_h) if h[1] > h[0] else np.array([h[0]])
    ws = np.linspace(*omega, n_w) if omega[1] > omega[0] else np.array([omega[0]])
    rows = [(d, rho, hh, w) for d, rho in spheres for hh in hs for w in ws]
    a = np.array(rows, float)
    m = a.shape[0]
    return {"group": np.array([group] * m, dtype=object), "d": a[:, 0], "rho": a[:, 1],
            "rho_g": np.full(m, bed[0]), "phi": np.full(m, bed[1]), "h": a[:, 2], "omega": a[:, 3],
            "g": np.full(m, float(g))}


def _spheres(spheres):
    try:
        out = [(float(d), float(rho)) for d, rho in spheres]
    except (TypeError, ValueError):
        raise ValueError(f"plan: spheres must be (d [m], rho [kg/m^3]) pairs, got {spheres!r}") from None
    if not out:
        raise ValueError("plan: spheres is empty; give at least one (d [m], rho [kg/m^3]) pair")
    for d, rho in out:
        if not (d > 0 and rho > 0 and math.isfinite(d) and math.isfinite(rho)):
            raise ValueError(f"plan: sphere (d = {d:g} m, rho = {rho:g} kg/m^3) must have d > 0 and rho > 0")
    return out


def _bed(bed, existing, group):
    if bed is None:
        if existing is None:
            raise ValueError("plan: give bed=(rho_g [kg/m^3], phi) of the granular bed")
        c = existing.columns
        sel = existing.group == group
        beds = sorted(set(zip(c["rho_g"][sel].tolist(), c["phi"][sel].tolist())))
        if len(beds) != 1:
            raise ValueError(f"plan: group {group!r} has {len(beds)} beds (rho_g, phi) {beds}; give bed=")
        return beds[0]
    try:
        rho_g, phi = (float(v) for v in bed)
    except (TypeError, ValueError):
        raise ValueError(f"plan: bed must be (rho_g [kg/m^3], phi), got {bed!r}") from None
    if not (rho_g > 0 and 0 < phi < 1 and math.isfinite(rho_g)):
        raise ValueError(f"plan: bed (rho_g = {rho_g:g}, phi = {phi:g}) needs rho_g > 0 and 0 < phi < 1")
    return rho_g, phi


def plan(knowledge: "FitResult | Mapping[str, float]", n: int, *, spheres: Sequence[tuple[float, float]],
         h: tuple[float, float], omega: tuple[float, float], bed: tuple[float, float] | None = None,
         criterion: str = "D", against: str | None = None, noise: float | None = None, group: str | None = None,
         spin_law: str = "linear", keep: float = 2.0, chi_margin: float = 0.9, grid: tuple[int, int] = (16, 11),
         g: float = 9.81, extrapolate: bool = False) -> Plan:
    """Choose n drops that teach the most about the parameters.

    knowledge: a `FitResult` (its values, and its data as information already
        held), or a mapping of parameter values {"Kv": , "Kz0": , spin law
        parameters, and "tau" for spin decay} with `noise` given.
    n: number of drops to plan (>= 1); a drop may be chosen more than once.
    spheres: (d [m], rho [kg/m^3]) pairs available. bed: (rho_g [kg/m^3], phi)
        (default: the fit's bed for `group`). h: (min, max) drop height [m], > 0.
        omega: (min, max) spin [rad/s], >= 0.
    criterion: "D", "A", a parameter name (e.g. "C") or "discriminate" (then
        against: the rival spin law, e.g. "saturating"); see the module docstring.
    noise: relative noise of a measured depth (default: the fit's residual scale).
    group: the bed's group label (needed when the fit has several; default
        "plan" from values). spin_law: the law of a values mapping.
    keep: for a one-parameter criterion, every other stderr stays within keep
        (>= 1) times its D-optimal value. chi_margin: a drop is valid only if
        |chi(nu)| <= chi_margin (< 1). grid: (heights, spins) of the candidate
        grid per sphere. g: gravity [m/s^2].
    extrapolate: on a fit, candidates outside its data's range in (H~0, nu) (the
        rule of `FitResult.predict`) are left out unless this is True; then the
        plan flags each such drop (drops["extrapolated"]) and warns.
    Returns a `Plan`.
    """
    check_x64("jaxpen.plan")
    layout, values, law, group, existing, sd_old, noise = _knowledge(
        knowledge, spin_law=spin_law, noise=noise, group=group)
    names, free, decay = layout.names, layout.free, layout.decay
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"plan: n must be an integer >= 1 (the number of drops), got {n!r}")
    n = int(n)
    if not (math.isfinite(noise) and noise > 0):
        raise ValueError(f"plan: noise = {noise!r} must be a positive relative error (e.g. 0.02)")
    if not 0 < chi_margin < 1:
        raise ValueError(f"plan: chi_margin = {chi_margin!r} must be in (0, 1)")
    if not keep >= 1:
        raise ValueError(f"plan: keep = {keep!r} must be >= 1")
    grid = tuple(int(k) for k in grid)
    if len(grid) != 2 or min(grid) < 1:
        raise ValueError(f"plan: grid = {grid!r} must be two counts >= 1 (heights, spins)")
    planned = [nm for nm, f in zip(names, free) if f]
    if criterion in ("Kv", "Kz0"):
        criterion = Layout.name(criterion, group)
    if criterion not in CRITERIA and criterion not in planned:
        raise ValueError(f"plan: criterion {criterion!r} must be one of {list(CRITERIA)} or a parameter, {planned}")
    if criterion == "discriminate":
        if against is None:
            raise ValueError("plan: criterion 'discriminate' needs against=, the rival spin law")
        against = get_spin_law(against).name
        if against == law.name:
            raise ValueError(f"plan: against = {against!r} is the law planned for; name a different law")
    spheres = _spheres(spheres)
    h, omega = _range("h", h, positive=True), _range("omega", omega, positive=False)
    bed = _bed(bed, existing, group)
    limits = {"spheres": spheres, "bed": bed, "h": h, "omega": omega, "chi_margin": chi_margin, "keep": keep,
              "grid": grid}

    cand = _candidates(spheres, bed, h, omega, grid, g, group)
    m = cand["h"].shape[0]
    truth = dict(zip(names, values))
    nu = spin_ratio(cand["omega"], cand["d"], cand["h"], cand["g"])
    chi = np.abs(np.asarray(law.chi(jnp.asarray(nu), {p: truth[p] for p in law.params})))
    ok = chi <= chi_margin  # screened before the ODE: a drop with |chi| >= 1 would run to its step budget
    if not ok.any():
        raise ValueError(f"plan: no valid drop within the limits: |chi(nu)| > {chi_margin:g} for every candidate "
                         f"(nu from {nu.min():.3g} to {nu.max():.3g}); lower omega or raise h")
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
    keep_rows = np.concatenate([np.ones(n_old, bool), valid])
    cols = {k: v[keep_rows] for k, v in cols.items()}
    depth, U = depth[keep_rows], U[valid]
    stat = math.nan
    if criterion in ("D", "A"):
        design = select(criterion, F0, U, n)
    elif criterion == "discriminate":
        var = np.concatenate([sd_old**2 if n_old else np.zeros(0), np.full(U.shape[0], noise**2)])
        fixed = {nm: v for nm, v, f in zip(names, values, free) if not f}
        design, stat = discriminate(truth, fixed, against, decay, cols, np.log(depth), var, n_old, n)
    else:
        d_opt = select("D", F0, U, n)
        var_d = np.diag(covariance(F0 + U[d_opt].T @ U[d_opt]))
        limit = np.where(np.isfinite(var_d), keep**2 * var_d, np.inf)
        k = planned.index(criterion)
        limit[k] = np.inf
        design = select(k, F0, U, n, start=d_opt, limit=limit)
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
    return Plan(criterion=criterion, against=against, spin_law=law.name, decay=decay, group=group,
                names=tuple(planned), values=values[free], noise=noise, drops=drops, stderr_before=before,
                fixed={nm: float(v) for nm, v, f in zip(names, values, free) if not f},
                stderr_after=after, discrimination=stat, existing=existing, limits=limits, n_candidates=m,
                n_valid=int(valid.sum()), candidates={k: v[n_old:] for k, v in cols.items()})


def predicted_stderr(knowledge: "FitResult | Mapping[str, float]", drops: Mapping, *, noise: float | None = None,
                     group: str | None = None, spin_law: str = "linear") -> dict[str, float | None]:
    """Predicted standard errors {name: stderr [natural units]} of the parameters
    after the drops `drops` (data-format columns without delta: d, rho, rho_g, phi,
    h, omega [, g]) are measured with relative depth noise `noise` and added to the
    knowledge (a `FitResult` and its data, or parameter values as for `plan`).
    None for an undetermined parameter. Raises ValueError for a drop the model
    cannot predict."""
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
