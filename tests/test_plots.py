"""A fit's figures, for a small synthetic fit: matplotlib Figures whose artists
hold the data and the fitted model (recomputed here from the data set's columns
and the fits' values), saved as the five PNGs at the dpi asked."""

import os
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image
from scipy.special import lambertw

import jaxpen
from jaxpen._fit.plots import FILES

pytestmark = pytest.mark.slow  # figure rendering

# (group, d, rho, rho_g, phi, Kv, Kz0), drops (h [m], omega [rad/s])
_GROUPS = {
    "lab": ((0.02, 8000.0, 2500.0, 0.6, 0.39, 7.2), [(0.01, 0), (0.05, 0), (0.2, 0), (0.8, 0), (0.05, 5), (0.05, 10),
                                                   (0.2, 0), (0.2, 8)]),
    "dem": ((0.015, 7865.0, 2600.0, 0.554, 0.68, 26.8), [(0.01, 0), (0.03, 0), (0.01, 150), (0.01, 300)]),
}
C_TRUE = 0.05
MIN_SEEN = 10  # pixels: a series seen in fewer is not seen (a marker's ring at 100 dpi is about 40)


def _exact_depth(d, rho, rho_g, phi, h, omega, Kv, Kz0, C=C_TRUE, g=9.81):
    """Closed-form depth [m] (Lambert W, docs/physics.md) with Kz = Kz0 (1 - C nu)."""
    L = np.pi * rho * d / (6 * rho_g * phi)
    nu = omega * d / np.sqrt(2 * g * h)
    Kz = Kz0 * (1 - C * nu)
    r = 2 * Kv / Kz
    xi = -(1 + r - r * Kv * 2 * h / L) * np.exp(-(1 + r))
    return L * (1 / Kz + (1 + lambertw(xi, 0).real) / (2 * Kv))


def tiny_fit(path):
    """Write a 12-row, two-group CSV at `path`; return (joint fit, stepwise fit)."""
    rng = np.random.default_rng(0)
    lines = ["group,d,rho,rho_g,phi,h,omega,delta,sigma"]
    for g, ((d, rho, rho_g, phi, Kv, Kz0), drops) in _GROUPS.items():
        for h, omega in drops:
            delta = _exact_depth(d, rho, rho_g, phi, h, omega, Kv, Kz0) * (1 + 0.01 * rng.standard_normal())
            lines.append(f"{g},{d},{rho},{rho_g},{phi},{h},{omega},{delta:.6g},{0.01 * delta:.3g}")
    path.write_text("\n".join(lines) + "\n")
    return jaxpen.fit(path), jaxpen.fit_stepwise(path)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    return tiny_fit(tmp_path_factory.mktemp("data") / "tiny.csv")


def test_figures_save_as_five_pngs_at_the_dpi_asked(fitted, tmp_path):
    joint, stepwise = fitted
    paths = joint.save_figures(tmp_path / "figs", baseline=stepwise, dpi=150)
    assert sorted(Path(p).name for p in paths) == sorted(FILES)
    for p in paths:
        with Image.open(p) as im:
            im.load()  # decodes every row: a truncated or corrupt file raises
            # PNG stores whole pixels per metre: 150 dpi is 5906 px/m, read back as 150.01
            assert im.format == "PNG" and im.info["dpi"] == pytest.approx((150, 150), abs=0.02), (p, im.info)


def _hex(c):
    from matplotlib.colors import to_hex

    return to_hex(c, keep_alpha=False)


def _xy(artist):
    """(x, y) columns an artist draws: a line's data, a scatter's offsets."""
    P = np.asarray(artist.get_xydata() if hasattr(artist, "get_xydata") else artist.get_offsets(), float)
    return P[:, 0], P[:, 1]


def _by_label(artists, start):
    found = [a for a in artists if a.get_label().startswith(start)]
    assert len(found) == 1, (start, [a.get_label() for a in artists])
    return found[0]


class _Drops:
    """What the figures should show, from the data set's columns and the fits'
    values alone: L, nu, the omega = 0 references (a geometric mean of a
    configuration's still drops), ratios and their errors, H~0, and model depths
    from scipy's Lambert W (`_exact_depth`), not from the figure code's batch."""

    def __init__(self, joint):
        self.c = c = {k: np.asarray(v, float) for k, v in joint.data.columns.items() if v is not None}
        self.group = np.asarray(joint.data.group, str)
        self.L = np.pi * c["rho"] * c["d"] / (6 * c["rho_g"] * c["phi"])
        self.nu = c["omega"] * c["d"] / np.sqrt(2 * c["g"] * c["h"])
        self.still = c["omega"] == 0
        self.rel = c["sigma"] / c["delta"]
        key = [(g, *(c[k][i] for k in ("d", "rho", "rho_g", "phi", "h"))) for i, g in enumerate(self.group)]
        self.configs = {}  # configuration -> (its spinning rows, its still rows), where it has both
        for k in dict.fromkeys(key):
            rows = np.array([kk == k for kk in key])
            if (rows & self.still).any() and (rows & ~self.still).any():
                self.configs[k] = (np.flatnonzero(rows & ~self.still), np.flatnonzero(rows & self.still))
        self.ref = np.full(len(key), np.nan)  # the reference depth of a spinning drop
        self.ratio_sigma = np.full(len(key), np.nan)  # sd of ln(delta / ref): the drop's and its mean's, in quadrature
        for spin, still in self.configs.values():
            self.ref[spin] = np.exp(np.mean(np.log(c["delta"][still])))
            self.ratio_sigma[spin] = np.sqrt(self.rel[spin] ** 2 + np.sum(self.rel[still] ** 2) / still.size ** 2)
        self.has_ref = np.isfinite(self.ref)
        self.ratio = c["delta"] / self.ref
        self.H0 = c["h"] / self.L + np.where(self.has_ref, self.ref, c["delta"]) / self.L

    def rows(self, *masks):
        return np.flatnonzero(np.logical_and.reduce(masks))

    def depth(self, fit, i, h=None, omega=None, Kz_factor=1.0, spin=True):
        """The model depth [m] of row(s) i at fit's Kv, Kz0 (times Kz_factor) and C
        (0 where not spin), at heights h and spins omega (the rows' own by default)."""
        c, g = self.c, self.group[i]
        Kv = np.array([fit.value(f"Kv[{x}]") for x in np.atleast_1d(g)]).reshape(np.shape(g))
        Kz0 = np.array([fit.value(f"Kz0[{x}]") for x in np.atleast_1d(g)]).reshape(np.shape(g))
        return _exact_depth(c["d"][i], c["rho"][i], c["rho_g"][i], c["phi"][i], c["h"][i] if h is None else h,
                            c["omega"][i] if omega is None else omega, Kv, Kz0 * Kz_factor,
                            C=fit.value("C") if spin else 0.0, g=c["g"][i])


# The model depths here are scipy's Lambert W of docs/physics.md, the figures' those of
# jaxpen's closed form (or its ODE, ~1e-11 apart): 1e-9 checks that each curve is the
# fitted model at the drops it names; no noise enters.
RTOL = 1e-9


def _check_fig3(fig, joint, D):
    (ax,) = _panels(fig)
    for g in joint.groups:
        rows = D.rows(D.group == g, D.still)
        x, y = _xy(_by_label(ax.collections, f"data: {g}"))
        np.testing.assert_allclose(x, D.H0[rows], rtol=1e-12)
        np.testing.assert_allclose(y, D.c["delta"][rows] / D.L[rows], rtol=1e-12)
        line = _by_label(ax.lines, f"ODE, {g}:")
        assert f"{joint.value(f'Kv[{g}]'):.3g}" in line.get_label() and f"{joint.value(f'Kz0[{g}]'):.3g}" in (
            line.get_label())
        x, y = _xy(line)  # (h~ + delta~0, delta~0): the drop height is x - y
        i0 = rows[0]
        np.testing.assert_allclose(y, D.depth(joint, i0, h=(x - y) * D.L[i0]) / D.L[i0], rtol=RTOL)
        assert x.min() <= D.H0[rows].min() and x.max() >= D.H0[rows].max()  # the curve spans the data
    # least squares of log delta~0 on log H~0 over every omega = 0 drop
    A_mat = np.stack([np.ones(D.still.sum()), np.log(D.H0[D.still])], axis=1)
    logA, alpha = np.linalg.lstsq(A_mat, np.log(D.c["delta"][D.still] / D.L[D.still]), rcond=None)[0]
    line = _by_label(ax.lines, "fit:")
    assert f"{np.exp(logA):.3f}" in line.get_label() and f"{alpha:.3f}" in line.get_label()
    x, y = _xy(line)
    np.testing.assert_allclose(y, np.exp(logA) * x**alpha, rtol=1e-9)
    x, y = _xy(_by_label(ax.lines, "paper:"))
    np.testing.assert_allclose(y, 0.49 * x**0.4, rtol=1e-12)


def _check_fig4(fig, joint, D):
    labels = {}  # colour -> legend text
    for leg in list(fig.legends) + [a.get_legend() for a in fig.axes if a.get_legend() is not None]:
        for h, t in zip(leg.legend_handles, leg.get_texts()):
            if hasattr(h, "get_marker") and h.get_marker() not in ("None", "", None):
                labels[_hex(h.get_color())] = t.get_text()
    for ax in _panels(fig):  # the full range and its zoom draw the same artists
        left = dict(D.configs)
        for cont in ax.containers:
            data, _, (bars,) = cont.lines
            x, y = _xy(data)
            match = [k for k, (spin, _) in left.items() if spin.size == x.size and np.allclose(D.nu[spin], x)]
            assert len(match) == 1, (x, match)
            g, d, _, _, _, h = match[0]
            spin, _ = left.pop(match[0])
            np.testing.assert_allclose(y, D.ratio[spin], rtol=1e-12)
            half = np.array([abs(s[1][1] - s[0][1]) / 2 for s in bars.get_segments()])
            np.testing.assert_allclose(half, D.ratio[spin] * D.ratio_sigma[spin], rtol=1e-12)
            col = _hex(data.get_markeredgecolor())
            (curve,) = [ln for ln in ax.lines if ln.get_linestyle() != "None" and _hex(ln.get_color()) == col]
            nu, r = _xy(curve)
            i0 = spin[0]
            omega = nu * np.sqrt(2 * D.c["g"][i0] * D.c["h"][i0]) / D.c["d"][i0]
            np.testing.assert_allclose(r, D.depth(joint, i0, omega=omega) / D.depth(joint, i0, omega=0.0), rtol=RTOL)
            assert nu.min() == 0 and nu.max() >= x.max()
            assert labels[col] == f"{g}: $d$ = {1e3 * d:.3g} mm, $h$ = {1e3 * h:.3g} mm", (labels, col)
        assert not left, left  # every configuration with a reference is drawn
        # the paper's line through (0, 1): least squares of ratio - 1 on nu over every such drop
        B = np.linalg.lstsq(D.nu[D.has_ref, None], D.ratio[D.has_ref] - 1, rcond=None)[0][0]
        (line,) = [ln for ln in ax.lines if ln.get_linestyle() == "-." and len(ln.get_xdata()) > 2]
        x, y = _xy(line)
        np.testing.assert_allclose(y, 1 + B * x, rtol=1e-12)
    assert any(s.endswith(f"$B$ = {B:.4f}") for s in _legend_labels(fig)), _legend_labels(fig)


def _check_chi(coll, fit, D, g):
    """A Fig. 5 point (nu, chi) of a drop: the Kz0 (1 - chi) that makes fit's model
    reproduce the measured ratio times the model's reference depth (the paper's step 2)."""
    rows = D.rows(D.group == g, D.has_ref)
    x, chi = _xy(coll)
    np.testing.assert_allclose(x, D.nu[rows], rtol=1e-12)
    target = D.depth(fit, rows, omega=0.0) * D.ratio[rows]
    np.testing.assert_allclose(D.depth(fit, rows, omega=0.0, Kz_factor=1 - chi, spin=False), target, rtol=RTOL)
    return x, chi


def _check_fig5(fig, joint, stepwise, D):
    (ax,) = _panels(fig)
    step_points = []
    for g in joint.groups:
        _check_chi(_by_label(ax.collections, f"{g}, per drop (joint fit's"), joint, D, g)
        if stepwise is not None:
            step_points.append(_check_chi(_by_label(ax.collections, f"{g}, per drop (stepwise)"), stepwise, D, g))
    fits = [("joint fit: linear law", joint.value("C"))]
    if stepwise is not None:
        nu, chi = (np.concatenate(v) for v in zip(*step_points))
        C_step = np.sum(nu * chi) / np.sum(nu**2)  # the paper's step 3: chi = C nu through the origin
        assert stepwise.value("C") == pytest.approx(C_step, rel=1e-12)
        fits.append(("stepwise fit: linear law", C_step))
    else:
        assert not [a for a in ax.collections + ax.lines if "stepwise" in a.get_label()]
    for start, C in fits:
        line = _by_label(ax.lines, start)
        assert f"$C$ = {C:.3g}" in line.get_label(), line.get_label()
        x, y = _xy(line)
        np.testing.assert_allclose(y, C * x, rtol=1e-12)
        assert x.max() >= D.nu.max()


def _solve_h_tilde(fit, D, i, H):
    """h~ with h~ + delta~0(h~) = H for row i (omega = 0): increasing in h~, so a bracketed root."""
    from scipy.optimize import brentq

    f = lambda ht: ht + D.depth(fit, i, h=ht * D.L[i], omega=0.0) / D.L[i] - H
    return brentq(f, 1e-12, H, xtol=1e-15, rtol=1e-14)


def _check_fig6(fig, joint, D):
    ax_model, ax_law, ax_rel = _panels(fig)
    g = max(joint.groups, key=lambda x: np.sum(D.group == x))  # the group with the most drops
    rows = D.rows(D.group == g)
    (coll,) = ax_rel.collections[-1:]
    x, y = _xy(coll)
    np.testing.assert_allclose(x, D.H0[rows], rtol=1e-12)
    np.testing.assert_allclose(y, D.nu[rows], rtol=1e-12)
    assert _legend_labels(fig) == [f"drops of group {g}"]
    note = " ".join(t.get_text() for t in ax_model.texts)
    assert f"group {g}" in note and all(f"{v:.3g}" in note for v in (
        joint.value(f"Kv[{g}]"), joint.value(f"Kz0[{g}]"), joint.value("C"))), note
    # the colour scale spans the model's and the law's depths over the surface drawn: both
    # increase with H~0 and nu, so their extremes lie at its corners (its data limits)
    (H_lo, nu_lo), (H_hi, nu_hi) = ax_model.dataLim.get_points()
    assert nu_lo == 0
    i0 = rows[0]
    corners = []
    for H, nu in ((H_lo, 0.0), (H_hi, nu_hi)):
        ht = _solve_h_tilde(joint, D, i0, H)
        omega = nu * np.sqrt(2 * D.c["g"][i0] * ht * D.L[i0]) / D.c["d"][i0]
        corners += [D.depth(joint, i0, h=ht * D.L[i0], omega=omega) / D.L[i0], 0.49 * H**0.4 * (1 + 0.08 * nu)]
    for ax in (ax_model, ax_law):
        levels = ax.collections[0].levels
        np.testing.assert_allclose([levels[0], levels[-1]], [min(corners[:2]), max(corners[2:])], rtol=1e-8)


def _check_residuals(fig, joint, D):
    # r / s = (ln delta_model - ln delta) / (sigma / delta), the model at the fitted values: the
    # fit's depths (the ODE's) and the closed form's differ by < 1e-10 relative, r / s by 1e-10 / s
    r = (np.log(D.depth(joint, np.arange(D.group.size))) - np.log(D.c["delta"])) / D.rel
    for ax, x in zip(_panels(fig), (D.nu, D.H0)):
        for g in joint.groups:
            for kind, m in (("$\\omega = 0$", D.still), ("spinning", ~D.still)):
                rows = D.rows(D.group == g, m)
                px, py = _xy(_by_label(ax.collections, f"{g}, {kind}"))
                np.testing.assert_allclose(px, x[rows], rtol=1e-12)
                np.testing.assert_allclose(py, r[rows], rtol=0, atol=1e-10 / D.rel.min())


def test_figures_draw_the_data_and_the_fitted_model(fitted):
    """Each figure's artists hold the data set's columns and the fitted model,
    recomputed here from the columns and the fits' values (`_Drops`); legends name
    what is drawn; every axis label states its unit."""
    joint, stepwise = fitted
    D = _Drops(joint)
    assert D.configs and D.has_ref.sum() == 5  # the spinning drops of tiny_fit all have a reference
    figs = joint.figures(baseline=stepwise)
    assert list(figs) == list(FILES) and all(isinstance(f, Figure) for f in figs.values())
    _check_fig3(figs[FILES[0]], joint, D)
    _check_fig4(figs[FILES[1]], joint, D)
    _check_fig5(figs[FILES[2]], joint, stepwise, D)
    _check_fig6(figs[FILES[3]], joint, D)
    _check_residuals(figs[FILES[4]], joint, D)
    for name in (FILES[0], FILES[2], FILES[4]):  # every labelled scatter and line is in the legend
        drawn = {a.get_label() for ax in _panels(figs[name]) for a in list(ax.collections) + list(ax.lines)}
        assert {t for t in drawn if not t.startswith("_")} <= set(_legend_labels(figs[name])), name
    # every axis (colour bars too) shows a dimensionless group (h/L, delta/L, nu, chi, r/s)
    # or a percentage, and its label says so
    for name, fig in figs.items():
        panels = _panels(fig)
        assert panels[0].get_ylabel() and all(ax.get_xlabel() for ax in panels), name
        for ax in fig.axes:
            for text in (ax.get_xlabel(), ax.get_ylabel()):
                assert not text or re.search(r"\((dimensionless|%)\)", text), (name, text)
    # without a stepwise fit, Fig. 5 shows the joint fit only, and the same points
    _check_fig5(joint.figures()[FILES[2]], joint, None, D)


def test_figures_save_in_this_process_in_each_format(fitted, tmp_path, monkeypatch):
    """save draws in the calling process (no fork beside JAX's threads: safe in a
    notebook), in each format asked for, and refuses an unknown one."""
    from jaxpen._files import style as _style

    joint, stepwise = fitted
    figs = {k: v for k, v in joint.figures(baseline=stepwise).items() if k in (FILES[2], FILES[4])}

    def no_fork():
        raise AssertionError("save forked")

    monkeypatch.setattr(os, "fork", no_fork)
    paths = _style.save(figs, tmp_path, formats=("png", "pdf"))
    assert sorted(Path(p).name for p in paths) == sorted(
        Path(k).with_suffix(s).name for k in figs for s in (".png", ".pdf"))
    for p in paths:
        head = Path(p).read_bytes()[:8]
        assert head.startswith(b"\x89PNG" if p.endswith(".png") else b"%PDF")
    again = _style.save(figs, tmp_path / "again")  # the same pixels every time
    assert all(Path(a).read_bytes() == (tmp_path / Path(a).name).read_bytes() for a in again)
    with pytest.raises(ValueError, match="formats must be"):
        _style.save(figs, tmp_path, formats=("jpeg",))


# ---- ready for a paper: titles only on request, legends and texts clear -------------------

@pytest.fixture(scope="module")
def paper_figures(fitted, tmp_path_factory):
    """{titles: {name: Figure}}: every figure jaxpen draws, for the tiny fits (the
    linear joint fit with its stepwise baseline, a saturating fit with its profile
    intervals, a comparison with a decay fit), without titles and with them."""
    from jaxpen._studies.compare import Comparison

    joint, stepwise = fitted
    sat = jaxpen.fit(joint.data, spin_law="saturating")
    sat.conf_interval()
    # with a decay fit, whose curve lies on its base law's when tau runs off to infinity
    comp = Comparison(rows=[], fits={"linear": joint, "linear + decay": jaxpen.fit(joint.data, decay=True),
                                     "saturating": sat}, folds=2, fixed={})
    plan = jaxpen.plan(joint, 3, jaxpen.Limits(spheres=[(0.02, 8000.0)], h=(0.01, 0.8), omega=(0.0, 10.0)), group="lab")
    prof = joint.profile("C")
    out = {}
    for titles in (False, True):
        figs = dict(joint.figures(baseline=stepwise, titles=titles))
        figs.update({f"saturating {k}": v for k, v in sat.figures(titles=titles).items() if k in (FILES[2], FILES[3])})
        figs.update({"compare": comp.figure(titles=titles), "plan": plan.figure(titles=titles),
                     "profile": prof.figure(titles=titles)})
        out[titles] = figs
    return out


def _panels(fig):
    """The figure's axes that show data (no colour bars, no hidden spare panels)."""
    return [ax for ax in fig.axes if ax.get_visible() and ax.get_label() != "<colorbar>"]


def _drawn_texts(fig, monkeypatch):
    """Draw fig (Agg); the Text artists drawn, with non-empty text, and the renderer."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    drawn = []
    draw = Text.draw

    def spy(self, renderer):
        if self.get_visible() and self.get_text().strip():
            drawn.append(self)
        return draw(self, renderer)

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    with monkeypatch.context() as m:
        m.setattr(Text, "draw", spy)
        canvas.draw()
    return drawn, canvas.get_renderer()


def test_no_titles_by_default_and_a_title_on_every_panel_with_the_switch(paper_figures):
    for titles, figs in paper_figures.items():
        for name, fig in figs.items():
            got = [(ax.get_title("left") + ax.get_title("center") + ax.get_title("right")).strip()
                   for ax in _panels(fig)]
            assert _panels(fig), name
            if titles:
                assert all(got), (name, got)
            else:
                assert not any(got) and not fig.get_suptitle(), (name, got, fig.get_suptitle())


def _data_points(ax):
    """Display coordinates of what ax draws in data coordinates and that a legend
    must not hide: scatter and marker centres, and points along every line,
    error bar and band outline (10 per segment), within the axes."""
    from matplotlib.collections import PathCollection

    pts = []

    def along(P):
        P = P[np.isfinite(P).all(axis=1)]
        if len(P) > 1:
            t = np.linspace(0.0, 1.0, 10)[:, None, None]
            pts.append((P[:-1] + t * (P[1:] - P[:-1])).reshape(-1, 2))
        pts.append(P)

    for line in ax.lines:
        tr = line.get_transform()
        if line.get_visible() and tr.contains_branch(ax.transData):
            along(tr.transform(line.get_xydata()))
    for coll in ax.collections:
        if not coll.get_visible() or type(coll).__name__.endswith("ContourSet"):
            continue
        if isinstance(coll, PathCollection):
            if coll.get_offset_transform().contains_branch(ax.transData):
                pts.append(coll.get_offset_transform().transform(coll.get_offsets()))
        elif coll.get_transform().contains_branch(ax.transData):
            for path in coll.get_paths():
                for poly in coll.get_transform().transform_path(path).to_polygons(closed_only=False):
                    along(np.asarray(poly))
    P = np.concatenate(pts) if pts else np.empty((0, 2))
    b = ax.bbox
    return P[(P[:, 0] >= b.x0) & (P[:, 0] <= b.x1) & (P[:, 1] >= b.y0) & (P[:, 1] <= b.y1)]


def test_legends_lie_in_the_figure_and_hide_no_data(paper_figures, monkeypatch):
    for titles, figs in paper_figures.items():
        for name, fig in figs.items():
            _, renderer = _drawn_texts(fig, monkeypatch)
            legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
            assert legends, name
            for leg in legends:
                box = leg.get_window_extent(renderer)
                assert (box.x0 >= -0.5 and box.y0 >= -0.5 and box.x1 <= fig.bbox.x1 + 0.5
                        and box.y1 <= fig.bbox.y1 + 0.5), (name, titles, box, fig.bbox)
                for ax in _panels(fig):
                    P = _data_points(ax)
                    hidden = (P[:, 0] > box.x0) & (P[:, 0] < box.x1) & (P[:, 1] > box.y0) & (P[:, 1] < box.y1)
                    assert not hidden.any(), (name, titles, [t.get_text() for t in leg.get_texts()], P[hidden][:5])


def _pixels(fig):
    """The figure drawn by Agg, as an (H, W, 4) array."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba()).copy()


def _unseen(fig):
    """[(label, pixels)] of the legend entries of fig whose artists change fewer than
    MIN_SEEN pixels when hidden: their handle where it is drawn, else those that carry
    the label as their gid (a proxy's), and an errorbar's lines."""
    drawn = [a for ax in _panels(fig) for a in ax.get_children()]
    full = _pixels(fig)
    out = []
    for label in _legend_labels(fig):
        mine = [a for a in drawn if label in (a.get_label(), a.get_gid()) and a.get_visible()]
        mine += [a for ax in _panels(fig) for c in ax.containers if c.get_label() == label
                 for a in c.get_children() if a is not None and a.get_visible()]
        for a in mine:
            a.set_visible(False)
        changed = int(np.any(_pixels(fig) != full, axis=-1).sum())
        for a in mine:
            a.set_visible(True)
        if changed < MIN_SEEN:
            out.append((label, changed))
    return out


def test_every_legend_entry_shows_pixels_no_other_series_covers(paper_figures):
    """Per figure and legend entry, the artists it names change the picture when
    hidden: some of their pixels are seen, not all under another series. A marker
    drawn exactly under another, a line under its twin or a band under the others
    fails, as a line drawn under an opaque copy of itself does here."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1], lw=1, label="hidden", zorder=1)
    ax.plot([0, 1], [0, 1], lw=3, label="on top", zorder=2)
    ax.legend()
    assert [label for label, _ in _unseen(fig)] == ["hidden"]
    plt.close(fig)
    for name, fig in paper_figures[False].items():
        assert _legend_labels(fig) and not _unseen(fig), (name, _unseen(fig))


def test_every_axis_has_a_label_or_shares_a_labelled_one(paper_figures):
    for name, fig in paper_figures[False].items():
        panels = _panels(fig)
        for ax in panels:
            for label, shared in ((ax.get_xlabel, ax.get_shared_x_axes()), (ax.get_ylabel, ax.get_shared_y_axes())):
                kin = [o for o in panels if shared.joined(ax, o)]
                assert label() or any(getattr(o, label.__name__)() for o in kin), (name, label.__name__, ax)


def test_no_text_is_cut_at_the_edge_of_the_figure_or_its_clip_box(paper_figures, monkeypatch):
    """Every text drawn (tick labels, axis labels, legends, notes, contour labels)
    lies inside the figure, and a clipped one (a contour label) inside its clip box."""
    for titles, figs in paper_figures.items():
        for name, fig in figs.items():
            texts, renderer = _drawn_texts(fig, monkeypatch)
            assert len(texts) > 10, name
            for t in texts:
                e = t.get_window_extent(renderer)
                assert e.x0 >= -0.5 and e.y0 >= -0.5 and e.x1 <= fig.bbox.x1 + 0.5 and e.y1 <= fig.bbox.y1 + 0.5, (
                    name, titles, t.get_text(), e, fig.bbox)
                clip = t.get_clip_box() if t.get_clip_on() else None
                if clip is not None:
                    assert (e.x0 >= clip.x0 - 0.5 and e.x1 <= clip.x1 + 0.5 and e.y0 >= clip.y0 - 0.5
                            and e.y1 <= clip.y1 + 0.5), (name, titles, t.get_text(), e, clip)


def test_parameter_names_are_set_in_math_type(paper_figures, monkeypatch):
    raw = re.compile(r"chi_max|Kz0|\bKv\b|\btau\b|(^|[^$])\bC = ")
    for titles, figs in paper_figures.items():
        for name, fig in figs.items():
            texts, _ = _drawn_texts(fig, monkeypatch)
            bad = [t.get_text() for t in texts if raw.search(t.get_text())]
            assert not bad, (name, titles, bad)
    labels = _legend_labels(paper_figures[False][f"saturating {FILES[2]}"])
    assert any(r"$\chi_{\max}$" in s and "$C$" in s for s in labels), labels


def _legend_labels(fig):
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    return [t.get_text() for leg in legends for t in leg.get_texts()]


def test_fig4_tells_configurations_apart_and_marks_its_zoom_with_an_outline(paper_figures):
    fig = paper_figures[False][FILES[1]]
    ax = fig.axes[0]
    # one model curve per spinning configuration with a reference: 2 in lab, 1 in dem
    curves = [line for line in ax.lines if len(line.get_xdata()) == 80]
    assert len(curves) == 3
    assert len({line.get_color() for line in curves}) == 3
    # the zoom region is an outline, not a grey band like the +-2 standard error swatch
    from matplotlib.patches import Rectangle

    assert [(type(p), p.get_fill(), p.get_linestyle()) for p in ax.patches] == [(Rectangle, False, "--")]
    labels = _legend_labels(fig)
    assert any("dashed box" in s for s in labels) and any("2 standard errors" in s for s in labels)
    assert sum(s.startswith(("lab:", "dem:")) for s in labels) == 3, labels


def test_every_model_curve_comes_from_one_batched_solve(fitted, monkeypatch):
    import jaxpen._fit.plots as plots

    joint, stepwise = fitted
    calls = []
    solve = plots.depth_and_jacobian

    def counting(*a, **kw):
        calls.append(1)
        return solve(*a, **kw)

    monkeypatch.setattr(plots, "depth_and_jacobian", counting)
    for titles in (False, True):
        plots.make_figures(joint, stepwise, titles=titles)
    assert len(calls) == 2
