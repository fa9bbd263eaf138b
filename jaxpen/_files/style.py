"""The look of every figure, and writing figures to files.

Figures are matplotlib `Figure` objects made without pyplot, so nothing global
changes and a notebook shows them; `save` writes them in the process that made
them (no fork, no second interpreter), so it is safe in a notebook and beside
JAX's threads.

A paper's figure has no title (its caption says what it shows), writes parameter
names in math type (`math_name`), and hides no data under a legend or a note:
`legend` and `notes` measure what an axes draws (`Drawn`, after a layout pass) and
take the first free spot, raise the top of the y range a little to free one, or
(`legend`) go below the axes, the figure growing to keep the axes' size.
"""

import math
from pathlib import Path

import matplotlib.ticker
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection, PolyCollection
from matplotlib.figure import Figure

from .io import atomic_open

DPI = 200
FORMATS = ("png", "pdf", "svg")
# zlib's fastest level for PNG: the same pixels in less time than the default 6
_SAVE_OPTIONS = {"png": {"pil_kwargs": {"compress_level": 1}}}
_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<")

STYLE = {
    "font.size": 9,
    "axes.labelsize": 10,
    "axes.titlesize": 10,
    "legend.fontsize": 8,
    "xtick.labelsize": 8.5,
    "ytick.labelsize": 8.5,
    "axes.grid": True,
    "grid.alpha": 0.25,
    "grid.linewidth": 0.5,
    "lines.linewidth": 1.4,
    "savefig.dpi": DPI,
}


def color(i):
    """The i-th colour of the palette (a group, a sphere, a model), cycling."""
    return _COLORS[i % len(_COLORS)]


def marker(i):
    """The i-th marker, cycling."""
    return _MARKERS[i % len(_MARKERS)]


def new_figure(nrows=1, ncols=1, *, figsize, **kw):
    """(Figure, axes) with constrained layout and an Agg canvas (no pyplot);
    figsize in inches. Its dpi is the files' (`DPI`): the text measured while the
    layout is found is measured once, for the file too (matplotlib keys its text
    and mathtext caches by dpi)."""
    fig = Figure(figsize=figsize, layout="constrained", dpi=DPI)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **kw)


def plain_log_ticks(axis):
    """Plain numbers (0.3, 1, 20) on a log axis instead of powers of ten; minor ticks
    labelled (2, 3, 5 x 10^k) only when the axis spans under about two decades."""
    lo, hi = sorted(axis.get_view_interval())
    axis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    if hi / lo < 120:
        def minor(v, _):
            m = v / 10 ** math.floor(math.log10(v) + 1e-9)
            return f"{v:g}" if any(abs(m - k) < 1e-6 for k in (2, 3, 5)) else ""
        axis.set_minor_formatter(matplotlib.ticker.FuncFormatter(minor))
    else:
        axis.set_minor_formatter(matplotlib.ticker.NullFormatter())


# ---- parameter names ----------------------------------------------------------------

_SYMBOLS = {"Kv": r"K_v", "Kz0": r"K_z(0)", "C": r"C", "chi_max": r"\chi_{\max}", "tau": r"\tau", "nu": r"\nu",
            "B": r"B", "A": r"A", "alpha": r"\alpha"}


def math_name(name):
    """A parameter's name in math type: "Kv[dem]" -> "$K_v$ (dem)", "chi_max" ->
    "$\\chi_{\\max}$"; a name without a symbol (a law of the user's) as it is."""
    base, _, group = name.partition("[")
    sym = f"${_SYMBOLS[base]}$" if base in _SYMBOLS else base
    return f"{sym} ({group[:-1]})" if group else sym


def math_values(values, fmt=".3g"):
    """"$K_v$ = 0.405, $C$ = 0.046" for {name: value}."""
    return ", ".join(f"{math_name(k)} = {v:{fmt}}" for k, v in values.items())


# ---- what an axes draws, in display coordinates ---------------------------------------

def _drawn(artist, transform, ax):
    return artist.get_visible() and transform.contains_branch(ax.transData)


def _sample(P, step):
    """Points every `step` px along the polyline P (n, 2) (NaN rows break it), and its vertices."""
    P = np.asarray(P, float).reshape(-1, 2)
    ok = np.isfinite(P).all(axis=1)
    a, b = P[:-1], P[1:]
    seg = ok[:-1] & ok[1:]
    a, b = a[seg], b[seg]
    k = np.clip(np.ceil(np.hypot(*(b - a).T) / step), 1, 20_000).astype(int)
    idx = np.repeat(np.arange(len(a)), k)
    frac = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
    return np.concatenate([P[ok], a[idx] + frac[:, None] * (b - a)[idx]])


class Drawn:
    """What `ax` draws in data coordinates, in display pixels after a draw: points
    (N, 2) with radii (N,) (markers, scatter points, lines and outlines sampled
    every 1.5 pt), filled paths (bands, filled contours) and text boxes. Lines in
    axes coordinates (axhline, axvline, axvspan: guides across the axes) are not
    counted."""

    def __init__(self, ax, renderer):
        self.ax, self.k = ax, ax.figure.dpi / 72.0  # pixels per point
        k, step = self.k, 1.5 * self.k
        pts, rad, self.fills = [], [], []

        def add(P, r):
            if len(P):
                pts.append(P)
                rad.append(np.broadcast_to(np.asarray(r, float), (len(P),)))

        for line in ax.lines:
            if not _drawn(line, line.get_transform(), ax):
                continue
            P = line.get_transform().transform(line.get_xydata())
            if line.get_linestyle() not in ("None", "none", "", " "):
                add(_sample(P, step), 0.5 * k * line.get_linewidth())
            if line.get_marker() not in (None, "None", "none", "", " "):
                add(P[np.isfinite(P).all(axis=1)], 0.5 * k * line.get_markersize())
        for coll in ax.collections:
            if isinstance(coll, PathCollection):  # scatter
                if _drawn(coll, coll.get_offset_transform(), ax) and len(coll.get_offsets()):
                    P = coll.get_offset_transform().transform(coll.get_offsets())
                    sizes = coll.get_sizes() if len(coll.get_sizes()) else np.array([36.0])
                    add(P, 0.5 * k * np.sqrt(np.resize(sizes, len(P))))
                continue
            if not _drawn(coll, coll.get_transform(), ax):
                continue
            filled = isinstance(coll, PolyCollection) or getattr(coll, "filled", False)
            lw = float(np.max(coll.get_linewidths())) if len(coll.get_linewidths()) else 1.0
            for path in coll.get_paths():
                path = coll.get_transform().transform_path(path)
                if filled:
                    self.fills.append(path)
                for poly in path.to_polygons(closed_only=False):
                    add(_sample(poly, step), 0.5 * k * lw)
        for patch in ax.patches:
            if _drawn(patch, patch.get_transform(), ax):
                path = patch.get_transform().transform_path(patch.get_path())
                if patch.get_fill():
                    self.fills.append(path)
                for poly in path.to_polygons(closed_only=False):
                    add(_sample(poly, step), 0.5 * k * patch.get_linewidth())
        self.texts = [t.get_window_extent(renderer) for t in ax.texts if t.get_visible() and t.get_text()]
        P = np.concatenate(pts) if pts else np.empty((0, 2))
        R = np.concatenate(rad) if rad else np.empty(0)
        box = ax.bbox
        keep = (P[:, 0] >= box.x0 - 1) & (P[:, 0] <= box.x1 + 1) & (P[:, 1] >= box.y0 - 1) & (P[:, 1] <= box.y1 + 1)
        self.points, self.radii = P[keep], R[keep]

    def covers(self, bbox, pad=1.5):
        """Whether the display box `bbox` covers anything drawn (within `pad` pt)."""
        pad *= self.k
        x0, y0, x1, y1 = bbox.x0 - pad, bbox.y0 - pad, bbox.x1 + pad, bbox.y1 + pad
        P, r = self.points, self.radii
        dx = np.maximum(np.maximum(x0 - P[:, 0], P[:, 0] - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - P[:, 1], P[:, 1] - y1), 0.0)
        if np.any(np.hypot(dx, dy) <= r):
            return True
        grid = np.stack(np.meshgrid(np.linspace(x0, x1, 9), np.linspace(y0, y1, 9)), -1).reshape(-1, 2)
        if any(path.contains_points(grid).any() for path in self.fills):
            return True
        return any(t.x0 < x1 and t.x1 > x0 and t.y0 < y1 and t.y1 > y0 for t in self.texts)

    def shrink_to_clear(self, bbox, pad=2.0):
        """The factor k <= 1 by which the y range of what is drawn below and beside
        the display box `bbox` must shrink towards the axes' bottom (the top of the
        y limits raised) to leave the box clear (by `pad` pt); 0 where nothing can."""
        pad *= self.k
        y0, H = self.ax.bbox.y0, self.ax.bbox.height
        P, r = self.points, self.radii
        near = (P[:, 0] + r >= bbox.x0 - pad) & (P[:, 0] - r <= bbox.x1 + pad)
        c, q = (P[near, 1] - y0) / H, (r[near] + pad) / H
        b = (bbox.y0 - y0) / H
        if np.any(q >= b):
            return 0.0
        up = c > 1e-9
        return float(min(1.0, np.min((b - q[up]) / c[up]))) if up.any() else 1.0


def keep_layout(figures):
    """Keeps each figure's last layout: its files are drawn without another
    constrained-layout pass. For figures whose last layout pass (`renderer`,
    `legend`, `notes`) followed every change but artists placed inside axes; a
    figure that grew for a legend below its axes (`outside_legend`) is laid out
    once more here, for its legend."""
    for fig in figures:
        if fig.legends:
            renderer(fig)
        fig.set_layout_engine(None)


def renderer(fig):
    """The figure laid out (its layout engine run, if it has one: text is measured,
    nothing drawn) and its renderer."""
    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)
    return fig.canvas.get_renderer()


# ---- legends and notes that cover nothing -----------------------------------------------

INSIDE = ("upper left", "upper right", "lower right", "lower left", "upper center", "lower center",
          "center left", "center right")


def _raise_top(ax, k):
    """Raise the top of ax's y limits so that the present range spans a fraction k of it."""
    scale = ax.yaxis.get_transform()
    lo, hi = scale.transform(np.asarray(ax.get_ylim(), float))
    ax.set_ylim(*scale.inverted().transform(np.array([lo, lo + (hi - lo) / k])))


def _clear_spots(jobs):
    """For each (ax, make, locs, headroom) of `jobs` (axes of one figure): the artist
    `make(loc)` at the first of `locs` where it covers nothing drawn; else, where
    raising the top of the y limits by at most a fraction `headroom` of the range
    frees an upper spot, the y limits so raised and the artist there; else None
    (every artist tried removed). An artist inside its axes leaves the layout as it
    is, so one layout pass serves every job, and one more checks the raised axes."""
    r = renderer(jobs[0][0].figure)
    out, raised = [], []
    for ax, make, locs, headroom in jobs:
        drawn = Drawn(ax, r)
        best, art = (0.0, None), None
        for loc in locs:
            trial = make(loc)
            box = trial.get_window_extent(r)
            trial.remove()
            if not drawn.covers(box):
                art = make(loc)
                break
            if loc.startswith("upper"):
                best = max(best, (drawn.shrink_to_clear(box), loc), key=lambda t: t[0])
        k, loc = best
        if art is None and loc is not None and k >= 1.0 / (1.0 + headroom):
            raised.append((len(out), ax, make, loc, ax.get_ylim()))
            _raise_top(ax, 0.97 * k)
        out.append(art)
    if raised:
        r = renderer(jobs[0][0].figure)  # the new tick labels may move the axes: check again
        for i, ax, make, loc, ylim in raised:
            art = make(loc)
            if Drawn(ax, r).covers(art.get_window_extent(r)):
                art.remove()
                ax.set_ylim(ylim)
            else:
                out[i] = art
    return out


def legend(ax, handles, *, locs=INSIDE, headroom=0.25, **kw):
    """A legend of `handles` on `ax` where it covers nothing drawn (see `Drawn`):
    at the first of `locs` that is free, else in an upper spot freed by raising the
    top of the y limits by at most `headroom` of their range, else below the axes
    (`outside_legend`). Returns it. Call it when the axes are complete: their
    artists and limits final."""
    kw = {"framealpha": 0.9, **kw}
    (leg,) = _clear_spots([(ax, lambda loc: ax.legend(handles=handles, loc=loc, **kw), locs, headroom)])
    return leg if leg is not None else outside_legend(ax.figure, handles, **kw)


def outside_legend(fig, handles, **kw):
    """A figure legend below every axes, in as many columns as fit the figure's
    width; the figure grows by the legend's height, so that the axes keep their
    size, and widens where even one column is wider than it."""
    r = fig.canvas.get_renderer()  # a legend's size is its content's, whatever the layout: no layout pass
    w, h = fig.get_size_inches()
    kw = {k: v for k, v in kw.items() if k not in ("loc", "ncols", "ncol")}
    for ncols in range(len(handles), 0, -1):
        leg = fig.legend(handles=handles, loc="outside lower center", ncols=ncols, **kw)
        e = leg.get_window_extent(r)
        if e.width / fig.dpi <= w - 0.15 or ncols == 1:
            break
        leg.remove()
    fig.set_size_inches(max(w, e.width / fig.dpi + 0.2), h + e.height / fig.dpi + 0.1)
    return leg


def notes(items, *, locs=("upper left", "upper right", "lower right", "lower left"), headroom=0.5, **prop):
    """A short text (an `AnchoredText`) in a corner of each axes, for each (ax, text)
    of `items` (axes of one figure): where it covers nothing drawn, the top of the y
    limits raised if need be (as for `legend`); in the first corner where nothing
    frees one. One layout pass places them all (two where a y range is raised)."""
    from matplotlib.offsetbox import AnchoredText

    prop = {"size": 7, **prop}

    def maker(ax, text):
        return lambda loc: ax.add_artist(AnchoredText(text, loc=loc, prop=prop, frameon=False, pad=0.2,
                                                      borderpad=0.3))

    makes = [maker(ax, text) for ax, text in items]
    placed = _clear_spots([(ax, make, locs, headroom) for (ax, _), make in zip(items, makes)])
    return [art or make(locs[0]) for art, make in zip(placed, makes)]


def panel_label(ax, label):
    """"(a)" just above the top-left corner of `ax`, in bold."""
    from matplotlib.transforms import ScaledTranslation

    return ax.text(0.0, 1.0, label, transform=ax.transAxes + ScaledTranslation(0, 3 / 72, ax.figure.dpi_scale_trans),
                   ha="left", va="bottom", fontsize=9, fontweight="bold")


def save(figures, outdir, *, dpi=DPI, formats=("png",)):
    """Write {file name: Figure} into `outdir` (created), once per format of
    `formats` ("png", "pdf", "svg"; the name's own suffix is replaced), each file
    atomically; returns the paths written (str)."""
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise ValueError(f"formats must be a non-empty sequence of {FORMATS}, got {tuple(formats)!r}")
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures.items():
        for fmt in formats:
            path = outdir / Path(name).with_suffix(f".{fmt}").name
            with atomic_open(path, "wb") as f:
                fig.savefig(f, format=fmt, dpi=dpi, **_SAVE_OPTIONS.get(fmt, {}))
            paths.append(str(path))
    return paths
