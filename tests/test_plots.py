"""A fit's figures: matplotlib Figures, saved as the five PNGs at >= 150 dpi, for a
small synthetic fit."""

import os
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image
from scipy.special import lambertw

import jaxpen
from jaxpen._plots import FILES

pytestmark = pytest.mark.slow  # figure rendering

# (group, d, rho, rho_g, phi, Kv, Kz0), drops (h [m], omega [rad/s])
_GROUPS = {
    "lab": ((0.02, 8000.0, 2500.0, 0.6, 0.39, 7.2), [(0.01, 0), (0.05, 0), (0.2, 0), (0.8, 0), (0.05, 5), (0.05, 10),
                                                   (0.2, 0), (0.2, 8)]),
    "dem": ((0.015, 7865.0, 2600.0, 0.554, 0.68, 26.8), [(0.01, 0), (0.03, 0), (0.01, 150), (0.01, 300)]),
}
C_TRUE = 0.05


def _exact_depth(d, rho, rho_g, phi, h, omega, Kv, Kz0, g=9.81):
    """Closed-form depth [m] (Lambert W, docs/physics.md) with Kz = Kz0 (1 - C nu)."""
    L = np.pi * rho * d / (6 * rho_g * phi)
    nu = omega * d / np.sqrt(2 * g * h)
    Kz = Kz0 * (1 - C_TRUE * nu)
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


def test_figures_are_figures_and_save_as_five_pngs(fitted, tmp_path):
    joint, stepwise = fitted
    figs = joint.figures(baseline=stepwise)
    assert list(figs) == list(FILES) and all(isinstance(f, Figure) for f in figs.values())
    paths = joint.save_figures(tmp_path / "figs", baseline=stepwise)
    assert sorted(p.split("/")[-1] for p in paths) == sorted(FILES)
    for p in paths:
        with Image.open(p) as im:
            assert im.format == "PNG"
            assert min(im.info["dpi"]) >= 150, (p, im.info.get("dpi"))
            assert im.size[0] >= 600 and im.size[1] >= 400, (p, im.size)
            # not a blank canvas: a real figure has many distinct colours
            assert len(im.convert("RGB").getcolors(maxcolors=1 << 20) or ()) > 50, p
        assert (tmp_path / "figs" / p.split("/")[-1]).stat().st_size > 20_000, p
    # without a stepwise fit, Fig. 5 shows the joint law only and nothing breaks
    again = joint.save_figures(tmp_path / "figs2")
    assert len(again) == 5


def test_figures_save_in_this_process_in_each_format(fitted, tmp_path, monkeypatch):
    """save draws in the calling process (no fork beside JAX's threads: safe in a
    notebook), in each format asked for, and refuses an unknown one."""
    from jaxpen import _style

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
    intervals), without titles and with them."""
    from jaxpen._compare import Comparison

    joint, stepwise = fitted
    sat = jaxpen.fit(joint.data, spin_law="saturating")
    sat.conf_interval()
    comp = Comparison(rows=[], fits={"linear": joint, "saturating": sat}, folds=2, fixed={})
    plan = jaxpen.plan(joint, 3, group="lab", spheres=[(0.02, 8000.0)], h=(0.01, 0.8), omega=(0.0, 10.0))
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
    import re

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
    import jaxpen._plots as plots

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
