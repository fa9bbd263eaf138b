"""Figures of a fit: the paper's Figs. 3-6 redrawn for a data set, plus residuals.

`make_figures(result, baseline)` draws five figures (matplotlib `Figure` objects,
made without pyplot; `_files.style.save` writes them):

    fig3_depth_vs_total_distance.png   delta~0 against H~0 = h~ + delta~0 (omega = 0), log-log
    fig4_ratio_vs_nu.png               delta / delta0 against nu (spinning drops with a reference)
    fig5_kz_reduction_vs_nu.png        chi = (Kz(0) - Kz(nu)) / Kz(0) against nu
    fig6_surface.png                   model delta~(H~0, nu) beside A H~0^alpha (1 + B nu)
    residuals.png                      weighted residuals of the joint fit against nu and H~0

Every model curve of every figure, with its gradient in the fitted parameters for
the +-2 standard-error bands, comes from ONE forward-mode call on a flat batch
(padded to a multiple of the solver's chunk size), because JAX compiles per array
shape: the closed-form depth (Lambert W0, the ODE's model to ~1e-11, much cheaper to
compile), or the ODE with spin decay. Points flagged invalid (status != 0, e.g. a
spin law with |chi| >= 1 and so no stopping point) are not drawn.

The figures are made for a paper: no titles unless `titles=True` (what a title
said is in the axis labels, legends and notes), panel letters on the multi-panel
figures, parameter names in math type, and legends where they hide no data
(`_files.style.legend`). Fig. 4 gives each spinning configuration a colour (its data
and its model curve) and each group a marker.
"""

import math
from statistics import NormalDist

import matplotlib
import matplotlib.ticker
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from .._data.drops import configuration_keys
from .._files.style import STYLE, keep_layout, legend, math_name, math_values, panel_label, plain_log_ticks
from .._files.style import color as _color
from .._files.style import marker as _marker
from .._files.style import new_figure as _figure
from .._inference.objective import depth_and_jacobian
from .._inference.params import Layout
from .._inference.stats import delta_method
from .stepwise import chi_per_drop
from .surface import PAPER_A, PAPER_ALPHA, fig6

FILES = (
    "fig3_depth_vs_total_distance.png",
    "fig4_ratio_vs_nu.png",
    "fig5_kz_reduction_vs_nu.png",
    "fig6_surface.png",
    "residuals.png",
)


# ---- one batch for every model point ----------------------------------------------

class _Batch:
    """Collects drops (SI inputs) for one `penetration` call; `add` returns a slice
    into the result, `solve` runs the call and returns (depth [m], L [m], ok)."""

    KEYS = ("d", "rho", "rho_g", "phi", "h", "omega", "g", "group")

    def __init__(self):
        self.parts = {k: [] for k in self.KEYS}
        self.n = 0

    def add(self, **x):
        m = max(np.size(v) for v in x.values())
        for k in self.KEYS:
            self.parts[k].append(np.broadcast_to(np.asarray(x[k], float), (m,)).ravel())
        s = slice(self.n, self.n + m)
        self.n += m
        return s

    def solve(self, problem, fit):
        """Depths [m] (n,) (NaN where invalid) and their gradients (n, P) in the
        fit's natural parameters, for the uncertainty bands."""
        x = {k: np.concatenate(v) for k, v in self.parts.items()}
        gidx = x.pop("group").astype(int)
        # The closed form is the ODE's model to ~1e-11 and far cheaper to trace and
        # compile; a picture needs no more. Spin decay has no closed form.
        method = "ode" if problem.layout.decay else "exact"
        depth, J, status = depth_and_jacobian(fit.values, x, gidx, problem.law, problem.layout.decay,
                                              problem.layout.n_groups, method)
        ok = (status == 0) & np.isfinite(depth)
        return np.where(ok, depth, np.nan), J


_BAND_PATCH = Patch(facecolor="0.6", alpha=0.35, lw=0, label=r"shaded: model $\pm$ 2 standard errors (delta method)")


def _band(grad, fit):
    """One standard error of a model curve from its gradient rows (delta method)."""
    return np.asarray(delta_method(grad, fit.covariance))


def _omega_for(nu, h, d, g):
    """omega [rad/s] giving nu = omega d / sqrt(2 g h) (h > 0)."""
    return nu * np.sqrt(2.0 * g * h) / d


def _L(d, rho, rho_g, phi):
    return np.pi * rho * d / (6.0 * rho_g * phi)


def _log_range(lo, hi, pad=0.15, min_width=1.0):
    """(lo, hi) widened by `pad` decades each side, and to at least `min_width` decades."""
    a, b = math.log10(lo), math.log10(hi)
    mid, half = 0.5 * (a + b), max(0.5 * (b - a) + pad, 0.5 * min_width)
    return 10 ** (mid - half), 10 ** (mid + half)


def _power_fit(H, dt):
    """Least squares of log dt = log A + alpha log H: (A, alpha)."""
    ok = (H > 0) & (dt > 0) & np.isfinite(H) & np.isfinite(dt)
    if ok.sum() < 2 or np.ptp(np.log(H[ok])) == 0:
        return math.nan, math.nan
    alpha, logA = np.polyfit(np.log(H[ok]), np.log(dt[ok]), 1)
    return float(math.exp(logA)), float(alpha)


def _pm(fit, name, level=0.95):
    """"+- stderr", or the profile interval where one was computed and value +-
    z stderr would misstate it (an open end, or an end off by more than 10 %)."""
    se = float(fit.stderr[fit.layout.index(name)])
    prof = fit.profiles.get((name, level))
    if prof is not None:
        iv, z = prof.interval, NormalDist().inv_cdf(0.5 * (1 + level))
        width = iv.high - iv.low
        wald = (fit.value(name) - z * se, fit.value(name) + z * se) if math.isfinite(se) else (math.nan, math.nan)
        off = not (abs(wald[0] - iv.low) <= 0.1 * width and abs(wald[1] - iv.high) <= 0.1 * width)
        if iv.open_low or iv.open_high or off:
            ends = [f"{v:.3g}" + ("*" if op else "") for v, op in ((iv.low, iv.open_low), (iv.high, iv.open_high))]
            return f" ({100 * level:g} % profile CI {ends[0]}–{ends[1]})"
    return f" ± {se:.2g}" if math.isfinite(se) and se > 0 else ""


def _spin_params(problem, fit):
    return {p: fit.value(p) for p in problem.law.params}


def _chi(problem, nu, params):
    return np.asarray(problem.law.chi(np.asarray(nu, float), params), float)


def _valid_nu_max(problem, params, nu_max, limit=1.0):
    """Largest nu <= nu_max with |chi| < limit on [0, nu] (the law's valid range)."""
    grid = np.linspace(0.0, nu_max, 2001)
    bad = np.abs(_chi(problem, grid, params)) >= limit
    return float(grid[np.argmax(bad) - 1]) if bad.any() else float(nu_max)


def _fig6_group(problem):
    """The group Fig. 6 draws: the one with the most drops (the first of a tie)."""
    return max(problem.layout.groups, key=lambda g: int(np.sum(problem.ds.group == g)))


MAX_CONFIG_COLORS = 12  # Fig. 4 colours each configuration up to this many, else each group


# ---- figures ----------------------------------------------------------------------

def make_figures(joint, stepwise=None, *, titles=False):
    """The five figures of a fit, {file name: Figure}.

    joint: the `FitResult` whose model is drawn; stepwise: a `StepwiseFit` (its
    ``chi`` holds the per-point chi Fig. 5 shows) or None; titles: give
    every axes a title (a paper's figure has none: its caption says it; what a
    reader needs of a title is in the axis labels, legends and notes either way).
    """
    problem = joint.problem
    ds, groups = problem.ds, problem.layout.groups
    c = ds.columns
    gidx = np.array([groups.index(g) for g in ds.group])
    L = _L(c["d"], c["rho"], c["rho_g"], c["phi"])
    h_t = c["h"] / L
    dt_meas = c["delta"] / L
    still = c["omega"] == 0
    is_ratio = problem.has_ref
    ratio_meas = np.exp(np.log(c["delta"]) - problem.log_ref)
    # H~0 of every row: h~ plus the omega = 0 depth (the measured reference where there is one).
    ref_t = np.where(is_ratio, np.exp(problem.log_ref) / L, dt_meas)
    H0 = h_t + ref_t
    Kv = {g: joint.value(Layout.name("Kv", g)) for g in groups}
    Kz0 = {g: joint.value(Layout.name("Kz0", g)) for g in groups}
    spin = _spin_params(problem, joint)

    batch = _Batch()

    # Fig. 3: omega = 0 curves per group over its H~0 range (extended).
    f3 = {}
    for gi, g in enumerate(groups):
        rows = (gidx == gi) & still
        rows = rows if rows.any() else gidx == gi
        i0 = np.flatnonzero(rows)[0]
        lo, hi = _log_range(H0[rows].min(), H0[rows].max())
        ht = np.concatenate([[0.0], np.logspace(-3, math.log10(max(hi * 1.05, 2e-3)), 120)])
        s = batch.add(d=c["d"][i0], rho=c["rho"][i0], rho_g=c["rho_g"][i0], phi=c["phi"][i0], h=ht * L[i0],
                      omega=0.0, g=c["g"][i0], group=gi)
        f3[g] = (s, ht, L[i0], lo, hi)

    # Fig. 4: ratio curves per spinning configuration (with a reference).
    keys = configuration_keys(ds)
    f4 = []

    def legend_order(k):  # by group, sphere, height
        i = np.flatnonzero(keys == k)[0]
        return (gidx[i], *(c[n][i] for n in ("d", "rho", "h", "rho_g", "phi")))

    for k in sorted(np.unique(keys[is_ratio]), key=legend_order):
        rows = (keys == k) & is_ratio
        i0 = np.flatnonzero(rows)[0]
        g = ds.group[i0]
        nu = np.linspace(0.0, problem.nu[rows].max() * 1.04, 80)
        s = batch.add(d=c["d"][i0], rho=c["rho"][i0], rho_g=c["rho_g"][i0], phi=c["phi"][i0], h=c["h"][i0],
                      omega=_omega_for(nu, c["h"][i0], c["d"][i0], c["g"][i0]), g=c["g"][i0], group=groups.index(g))
        f4.append((s, nu, groups.index(g), i0, k))

    # Fig. 6: a (h~, nu) grid with the fig6 group's coefficients.
    g6 = _fig6_group(problem)
    i6 = np.flatnonzero(ds.group == g6)[0]
    nu6_max = _valid_nu_max(problem, spin, 10.0, limit=0.95)
    ht6 = np.logspace(-3, math.log10(70.0), 70)
    nu6 = np.linspace(0.0, nu6_max, 51)
    HT, NU = np.meshgrid(ht6, nu6)
    s6 = batch.add(d=c["d"][i6], rho=c["rho"][i6], rho_g=c["rho_g"][i6], phi=c["phi"][i6], h=HT.ravel() * L[i6],
                   omega=_omega_for(NU.ravel(), HT.ravel() * L[i6], c["d"][i6], c["g"][i6]), g=c["g"][i6],
                   group=groups.index(g6))

    depth, grad = batch.solve(problem, joint)

    with matplotlib.rc_context(STYLE):
        figs = [
            _fig3(problem, joint, gidx, still, H0, dt_meas, f3, depth, grad, Kv, Kz0, titles),
            _fig4(problem, joint, gidx, is_ratio, ratio_meas, keys, f4, depth, grad, titles),
            _fig5(problem, joint, stepwise, titles),
            fig6(problem, joint, g6, HT, NU, depth[s6].reshape(HT.shape) / L[i6], spin,
                 H0[(ds.group == g6) & (c["h"] > 0)], problem.nu[(ds.group == g6) & (c["h"] > 0)], titles=titles),
            _residuals(problem, joint, gidx, still, H0, titles),
        ]
    keep_layout(figs)  # each figure's last statement places a legend or labels inside its axes
    return dict(zip(FILES, figs))


def _fig3(problem, joint, gidx, still, H0, dt_meas, f3, depth, grad, Kv, Kz0, titles):
    fig, ax = _figure(figsize=(5.2, 4.2))
    handles = []
    for gi, g in enumerate(problem.layout.groups):
        rows = (gidx == gi) & still
        if rows.any():
            handles.append(ax.scatter(H0[rows], dt_meas[rows], s=22, marker=_marker(gi), facecolor="none",
                                      edgecolor=_color(gi), linewidth=1.0, label=f"data: {g}", zorder=3))
        s, ht, Lg, lo, hi = f3[g]
        dtm = depth[s] / Lg
        Hm = ht + dtm
        keep = np.isfinite(dtm) & (Hm >= lo) & (Hm <= hi)
        se = _band(grad[s], joint) / Lg
        ax.fill_between(Hm[keep], (dtm - 2 * se)[keep], (dtm + 2 * se)[keep], color=_color(gi), alpha=0.2, lw=0,
                        zorder=1, gid=_BAND_PATCH.get_label())
        (line,) = ax.plot(Hm[keep], dtm[keep], color=_color(gi), lw=1.6, zorder=2,
                          label=f"ODE, {g}: {math_values({'Kv': Kv[g], 'Kz0': Kz0[g]})}")
        handles.append(line)
    A, alpha = _power_fit(H0[still], dt_meas[still])
    lo = min(v[3] for v in f3.values())
    hi = max(v[4] for v in f3.values())
    Hs = np.logspace(math.log10(lo), math.log10(hi), 200)
    if math.isfinite(A):
        handles.append(ax.plot(Hs, A * Hs**alpha, color="k", lw=1.2, ls="-.", zorder=1,
                               label=rf"fit: {A:.3f} $\tilde H_0^{{{alpha:.3f}}}$ (all $\omega=0$ data)")[0])
    handles.append(ax.plot(Hs, PAPER_A * Hs**PAPER_ALPHA, color="0.45", lw=0.8, ls="--", zorder=1,
                           label=rf"paper: {PAPER_A} $\tilde H_0^{{{PAPER_ALPHA}}}$")[0])
    handles.append(_BAND_PATCH)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"total distance $\tilde H_0 = h/L + \tilde\delta_0$ (dimensionless)")
    ax.set_ylabel(r"final depth $\tilde\delta_0 = \delta_0/L$ (dimensionless)")
    if titles:
        ax.set_title(r"Depth without spin ($\omega = 0$)")
    ax.grid(True, which="both", alpha=0.2)
    plain_log_ticks(ax.xaxis)
    plain_log_ticks(ax.yaxis)
    legend(ax, handles)
    return fig


def _config_labels(ds, f4):
    """One label per Fig. 4 configuration: group, sphere diameter and height, with
    the sphere's and the bed's densities where those alone tell two apart."""
    c = ds.columns

    def label(i, extra):
        text = f"{ds.group[i]}: $d$ = {1e3 * c['d'][i]:.3g} mm, $h$ = {1e3 * c['h'][i]:.3g} mm"
        if extra:
            text += rf", $\rho$ = {c['rho'][i]:.4g}, $\rho_g \phi$ = {c['rho_g'][i] * c['phi'][i]:.4g} kg/m$^3$"
        return text

    short = [label(i0, False) for *_, i0, _ in f4]
    return [label(i0, short.count(t) > 1) for t, (*_, i0, _) in zip(short, f4)]


def _fig4(problem, joint, gidx, is_ratio, ratio_meas, keys, f4, depth, grad, titles):
    nu = problem.nu
    err = ratio_meas * problem.log_ratio_sigma if problem.weighted else None
    nu_all = nu[is_ratio]
    # Zoom panel when one group's spins are confined to a small part of the nu range.
    gmax = [nu[is_ratio & (gidx == gi)].max() for gi in range(problem.layout.n_groups)
            if (is_ratio & (gidx == gi)).any()]
    zoom = len(gmax) > 1 and min(gmax) < 0.4 * max(gmax)
    ncol = 2 if zoom else 1
    fig, axes = _figure(1, ncol, figsize=(5.0 * ncol + 0.4, 4.2), squeeze=False)
    axes = axes[0]
    ratios = ratio_meas[is_ratio]
    B = float(np.sum(nu_all * (ratios - 1.0)) / np.sum(nu_all**2)) if is_ratio.any() else math.nan
    # A colour (and, past the palette, a line style) per configuration, a marker per
    # group; a colour per group where there are too many configurations to tell apart.
    per_config = len(f4) <= MAX_CONFIG_COLORS
    look = [(_color(j), ("-", "--", ":", "-.")[j // 8 % 4]) if per_config else (_color(gi), "-")
            for j, (_, _, gi, _, _) in enumerate(f4)]
    # the legend's entries (proxies): each drawn artist carries the label of the entry
    # that stands for it as its gid
    texts = (_config_labels(problem.ds, f4) if per_config else
             [f"{problem.layout.groups[gi]}: data, model (a line per configuration)" for _, _, gi, _, _ in f4])
    fit_text = rf"fit to all data: $1 + B\nu$, $B$ = {B:.4f}"
    for ax in axes:
        for (s, nus, gi, _, k), (col, ls), text in zip(f4, look, texts):
            rows = is_ratio & (keys == k)
            ax.errorbar(nu[rows], ratio_meas[rows], yerr=None if err is None else err[rows], fmt=_marker(gi), ms=4.5,
                        mfc="none", mec=col, ecolor=col, elinewidth=0.7, capsize=1.5, mew=1.0, ls="none", zorder=3,
                        gid=text)
            d = depth[s]
            r = d / d[0]
            keep = np.isfinite(r)
            g_log_ratio = grad[s] / d[:, None] - grad[s][:1] / d[0]
            se = r * _band(g_log_ratio, joint)
            ax.fill_between(nus[keep], (r - 2 * se)[keep], (r + 2 * se)[keep], color=col, alpha=0.12, lw=0, zorder=1,
                            gid=_BAND_PATCH.get_label())
            ax.plot(nus[keep], r[keep], color=col, ls=ls, lw=1.1, zorder=2, gid=text)
        if math.isfinite(B):
            x = np.linspace(0.0, nu_all.max() * 1.04, 50)
            ax.plot(x, 1.0 + B * x, color="k", ls="-.", lw=1.2, zorder=1, gid=fit_text)
        ax.axhline(1.0, color="0.6", lw=0.6, zorder=1)
        ax.set_xlabel(r"spin parameter $\nu = \omega_i d / v_i$ (dimensionless)")
        ax.set_ylabel(r"depth ratio $\delta/\delta_0$ (dimensionless)")
        ax.set_xlim(left=0)
    handles = []
    for (_, _, gi, _, _), (col, ls), text in zip(f4, look, texts):
        if text not in [h.get_label() for h in handles]:  # without a colour per configuration, one per group
            handles.append(Line2D([], [], color=col, ls=ls, lw=1.1, marker=_marker(gi), ms=4.5, mfc="none", mew=1.0,
                                  label=text))
    if handles:
        handles.append(_BAND_PATCH)
    if math.isfinite(B):
        handles.append(Line2D([], [], color="k", ls="-.", lw=1.2, label=fit_text))
    if titles:
        axes[0].set_title(("(a) " if zoom else "") + r"Depth with spin, relative to $\omega = 0$"
                          + (" (all data)" if zoom else ""))
    if zoom:
        ax = axes[1]
        xmax = min(gmax) * 1.08
        ax.set_xlim(0, xmax)
        inside = is_ratio & (nu <= xmax)
        lo = np.min(ratio_meas[inside] - (0 if err is None else err[inside]))
        hi = np.max(ratio_meas[inside] + (0 if err is None else err[inside]))
        pad = 0.05 * (hi - lo)
        ax.set_ylim(lo - pad, hi + pad)
        if titles:
            ax.set_title(rf"(b) zoom: $\nu \leq {xmax:.2g}$")
        else:
            panel_label(axes[0], "(a)")
            panel_label(axes[1], "(b)")
        box = rf"dashed box: the range of the zoom (b), $\nu \leq {xmax:.2g}$"
        axes[0].add_patch(Rectangle((0, lo - pad), xmax, hi - lo + 2 * pad, fill=False, edgecolor="0.25", ls="--",
                                    lw=0.9, zorder=4, gid=box))
        handles.append(Patch(facecolor="none", edgecolor="0.25", ls="--", lw=0.9, label=box))
    if handles:
        legend(axes[0], handles, title="markers: data; lines: model (joint fit)", title_fontsize=8)
    else:
        axes[0].text(0.5, 0.5, "no spinning drops with an $\\omega = 0$ reference\nin this data set",
                     transform=axes[0].transAxes, ha="center", va="center", color="0.4")
    return fig


def _fig5(problem, joint, stepwise, titles):
    fig, ax = _figure(figsize=(5.2, 4.2))
    nu_max = float(problem.nu.max()) if problem.nu.size and problem.nu.max() > 0 else 1.0
    handles = []
    points = []
    if problem.has_ref.any():  # the joint fit's own per-drop chi, at its Kv and Kz0
        Kv, Kz0, _ = joint.layout.split(joint.values)
        rows, chi, inside = chi_per_drop(problem, Kv, Kz0, joint.predicted)
        gi = np.asarray(problem.data.group)[rows]
        points.append(("per drop (joint fit's $K_v$, $K_z(0)$)", problem.nu[rows][inside], chi[inside], gi[inside],
                       True))
    if stepwise is not None and stepwise.method == "stepwise":
        points.append(("per drop (stepwise)", *stepwise.chi, False))
    for label, nu, chi, gi, filled in points:
        for k, g in enumerate(problem.layout.groups):
            m = gi == k
            if m.any():
                # the stepwise points as wider open rings drawn over the joint fit's filled
                # ones: where the two agree, a ring around a dot, each seen
                handles.append(ax.scatter(nu[m], chi[m], s=18 if filled else 58, marker=_marker(k),
                                          facecolor=_color(k) if filled else "none", edgecolor=_color(k),
                                          alpha=0.75 if filled else 1.0, linewidth=1.0, zorder=3 if filled else 4,
                                          label=f"{g}, {label}"))
        if nu.size:
            nu_max = max(nu_max, float(np.max(nu)))
    x = np.linspace(0.0, nu_max * 1.04, 400)

    def law_line(fit, ls, label):
        params = _spin_params(problem, fit)
        chi = _chi(problem, x, params)
        ok = np.abs(chi) < 1.0
        # one parameter a line: a profile interval makes a line long
        text = "\n".join(f"{math_name(p)} = {v:.3g}" + _pm(fit, p) for p, v in params.items())
        handles.append(ax.plot(x[ok], chi[ok], color="k", ls=ls, lw=1.4, zorder=2,
                               label=f"{label}: {problem.law.name} law,\n{text}"
                               + ("" if problem.layout.spin_free else " (not fitted: no spinning drops)"))[0])
        if not ok.all():
            nu_bad = x[np.argmax(~ok)]
            ax.axvline(nu_bad, color="0.5", ls=ls, lw=0.7)
            ax.annotate(rf"$|\chi| = 1$ at $\nu$ = {nu_bad:.3g}", (nu_bad, 0.98), xycoords=("data", "axes fraction"),
                        ha="right", va="top", rotation=90, fontsize=7, color="0.35")

    law_line(joint, "-", "joint fit")
    if stepwise is not None:
        law_line(stepwise, "--", "stepwise fit")
    ax.axhline(0.0, color="0.6", lw=0.6, zorder=0)
    ax.set_xlabel(r"spin parameter $\nu = \omega_i d / v_i$ (dimensionless)")
    ax.set_ylabel(r"$\chi = (K_z(0) - K_z(\nu)) / K_z(0)$ (dimensionless)")
    if titles:
        ax.set_title(r"Reduction of $K_z$ by spin")
    ax.set_xlim(left=0)
    legend(ax, handles)
    return fig


def _residuals(problem, joint, gidx, still, H0, titles):
    r = np.asarray(joint.residuals, float)
    weighted = problem.weighted
    ratios = joint.objective == "ratios"
    fig, axes = _figure(1, 2, figsize=(9.6, 3.9), sharey=True)
    r_is = r"$r = \ln\delta_\mathrm{model} - \ln\delta$"
    two_s = rf"$|r/s| = 2$; {r_is}, $s$: its stated relative error"  # the dotted lines' legend entry
    for ax, x, xlabel, log in (
        (axes[0], problem.nu, r"spin parameter $\nu = \omega_i d / v_i$ (dimensionless)", False),
        (axes[1], H0, r"total distance $\tilde H_0 = \tilde h + \tilde\delta_0$ (dimensionless)", True),
    ):
        handles = []
        for gi, g in enumerate(problem.layout.groups):
            for kind, m, face in (("$\\omega = 0$", still, _color(gi)),
                                  ("spinning" + (r" ($r$ of $\ln\delta/\delta_0$)" if ratios else ""), ~still,
                                   "none")):
                rows = (gidx == gi) & m & np.isfinite(r)
                if rows.any():
                    handles.append(ax.scatter(x[rows], r[rows], s=20, marker=_marker(gi), facecolor=face,
                                              edgecolor=_color(gi), linewidth=0.9, zorder=3, label=f"{g}, {kind}"))
        ax.axhline(0.0, color="k", lw=0.8, zorder=1)
        if weighted:
            for y in (-2.0, 2.0):
                ax.axhline(y, color="0.5", lw=0.6, ls=":", zorder=1, gid=two_s)
        ax.set_xlabel(xlabel)
        if log:
            ax.set_xscale("log")
            plain_log_ticks(ax.xaxis)
    if weighted:
        axes[0].set_ylabel(r"weighted residual $r/s$ (dimensionless)")
        handles.append(Line2D([], [], color="0.5", lw=0.6, ls=":", label=two_s))
    else:
        axes[0].set_ylabel(rf"residual {r_is} (unweighted)")
    if titles:
        fig.suptitle(f"Residuals of the {joint.method} fit ({joint.spin_law} law, objective: {joint.objective})",
                     fontsize=9)
        axes[0].set_title(r"against the spin parameter $\nu$")
        axes[1].set_title(r"against the total distance $\tilde H_0$")
    else:
        panel_label(axes[0], "(a)")
        panel_label(axes[1], "(b)")
    legend(axes[0], handles, fontsize=7.5)
    return fig
