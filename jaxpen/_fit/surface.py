"""Fig. 6 of a fit: the model's depth over (H~0, nu) beside the paper's scaling
law A H~0^alpha (1 + B nu), and their relative difference."""

import math

import numpy as np
from matplotlib.colors import LogNorm, TwoSlopeNorm
from matplotlib.font_manager import FontProperties
from matplotlib.lines import Line2D

from .._files.style import math_values, panel_label, plain_log_ticks, renderer
from .._files.style import new_figure as _figure

# The paper's reported scaling law (Fig. 6, and Fig. 3's reference line)
PAPER_A, PAPER_ALPHA, PAPER_B = 0.49, 0.4, 0.08


def _nice_levels(vmin, vmax):
    """Round contour-line values (1, 1.5, 2, 3, 4, 5, 7 x 10^k) inside [vmin, vmax]."""
    vals = [m * 10.0**k for k in range(math.floor(math.log10(vmin)) - 1, math.ceil(math.log10(vmax)) + 1)
            for m in (1, 1.5, 2, 3, 4, 5, 7)]
    return [v for v in vals if vmin < v < vmax]


def label_points(ax, cs, half, avoid=(), min_length=0.12):
    """Where to label a contour set: on each of its lines, the point nearest the
    line's middle (by length on the axes) that lies `half` px (half a label's
    largest side, whatever its rotation) inside the axes and off the display boxes
    `avoid`; lines shorter than `min_length` (axes fraction) go unlabelled.
    [(x, y)] in data coordinates, for ``ax.clabel(cs, manual=...)``; call it with
    the figure laid out."""
    to_axes = ax.transData + ax.transAxes.inverted()
    boxes = [b.transformed(ax.transAxes.inverted()) for b in avoid]
    mx, my = half / ax.bbox.width, half / ax.bbox.height
    out = []
    for segs in cs.allsegs:
        for seg in segs:
            if len(seg) < 2:
                continue
            A = to_axes.transform(seg)
            ok = np.isfinite(A).all(axis=1)
            s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(np.where(ok[:, None], A, 0.0), axis=0).T))])
            if s[-1] < min_length:
                continue
            ok &= (A[:, 0] > mx) & (A[:, 0] < 1 - mx) & (A[:, 1] > my) & (A[:, 1] < 1 - my)
            for b in boxes:
                ok &= ~((A[:, 0] > b.x0 - 0.04) & (A[:, 0] < b.x1 + 0.04) & (A[:, 1] > b.y0 - 0.04)
                        & (A[:, 1] < b.y1 + 0.04))
            if ok.any():
                j = np.flatnonzero(ok)
                out.append(tuple(seg[j[np.argmin(np.abs(s[j] - 0.5 * s[-1]))]]))
    return out


def _percent(v):
    return f"{v:g} %".replace("-", "\u2212")


def fig6(problem, joint, g6, HT, NU, DT, spin, H0_data, nu_data, *, titles=False):
    # x: H~0 = h~ + delta~0(h~) from the model's omega = 0 row (the grid's nu = 0 row).
    H = np.broadcast_to(HT[0] + DT[0], HT.shape)
    law = PAPER_A * H**PAPER_ALPHA * (1.0 + PAPER_B * NU)
    rel = 100.0 * (DT / law - 1.0)
    fig, axes = _figure(1, 3, figsize=(13.0, 4.3))
    vmin = min(np.nanmin(DT), law.min())
    vmax = max(np.nanmax(DT), law.max())
    norm = LogNorm(vmin, vmax)
    fill = np.geomspace(vmin, vmax, 40)
    lines = _nice_levels(vmin, vmax)
    cs = None
    Kv6, Kz06 = joint.layout.group_values(joint.values, g6)
    coefs = math_values({"Kv": Kv6, "Kz0": Kz06, **spin})
    law_text = rf"$\tilde\delta = {PAPER_A}\,\tilde H_0^{{{PAPER_ALPHA}}}\,(1 + {PAPER_B}\,\nu)$"
    rel_text = r"$100\,(\tilde\delta_\mathrm{model} / \tilde\delta_\mathrm{law} - 1)$"
    labelled = []  # (axes, contour lines, label format)
    for ax, Z, title, text in (
        (axes[0], DT, f"(a) model (ODE, joint fit, group {g6})\n{coefs}",
         f"model (ODE, joint fit), group {g6}:\n{coefs}"),
        (axes[1], law, "(b) scaling law (paper)\n" + law_text, "scaling law (paper):\n" + law_text),
    ):
        cs = ax.contourf(H, NU, Z, levels=fill, norm=norm, cmap="viridis")
        cs.set_edgecolor("face")  # no hairline seams between the levels in vector output (PDF, SVG)
        labelled.append((ax, ax.contour(H, NU, Z, levels=lines, colors="w", linewidths=0.6), "%g"))
        if titles:
            ax.set_title(title, fontsize=9, loc="left")
        else:
            ax.text(0.02, 0.97, text, transform=ax.transAxes, ha="left", va="top", fontsize=7.5,
                    bbox={"boxstyle": "round,pad=0.3", "facecolor": "white", "edgecolor": "0.6", "alpha": 0.85,
                          "linewidth": 0.5})
    cb = fig.colorbar(cs, ax=axes[:2], location="bottom", shrink=0.6, aspect=40, pad=0.02)
    cb.set_label(r"final depth $\tilde\delta = \delta / L$ (dimensionless): (a) model, (b) scaling law")
    cb.set_ticks(lines)
    cb.set_ticklabels([f"{v:g}" for v in lines])
    cb.minorticks_off()
    finite = np.isfinite(rel)
    lim = float(np.max(np.abs(rel[finite]))) if finite.any() else 1.0
    step = 10 ** math.floor(math.log10(max(lim, 1e-3) / 4))
    step *= 1 if lim / step <= 8 else (2 if lim / step <= 16 else 5)
    lim = step * math.ceil(lim / step)
    cr = axes[2].contourf(H, NU, rel, levels=np.linspace(-lim, lim, 2 * round(lim / step) * 2 + 1),
                          norm=TwoSlopeNorm(0.0, -lim, lim), cmap="RdBu_r")
    cr.set_edgecolor("face")
    labelled.append((axes[2], axes[2].contour(H, NU, rel, levels=np.arange(-lim, lim + step / 2, step), colors="k",
                                              linewidths=0.5, alpha=0.6), _percent))
    sel = (nu_data <= NU.max()) & (H0_data >= H.min()) & (H0_data <= H.max())
    if sel.any():
        axes[2].scatter(H0_data[sel], nu_data[sel], s=10, marker="o", facecolor="none", edgecolor="k",
                        linewidth=0.6, label=f"drops of group {g6}")
        # above the axes, clear of the surface (a title, if any, is on the left)
        axes[2].legend(handles=[Line2D([], [], ls="none", marker="o", ms=3.2, mfc="none", mec="k", mew=0.6,
                                       label=f"drops of group {g6}")],
                       loc="lower right", bbox_to_anchor=(1.0, 1.0), borderaxespad=0.2, fontsize=7.5, frameon=False,
                       handletextpad=0.3, borderpad=0.2)
    if titles:
        axes[2].set_title("(c) relative difference\n" + rel_text, fontsize=9, loc="left")
    cb2 = fig.colorbar(cr, ax=axes[2], location="bottom", shrink=0.9, aspect=30, pad=0.02)
    cb2.set_label(f"model vs scaling law: {rel_text} (%)")
    cb2.set_ticks(np.arange(-lim, lim + step / 2, 2 * step))
    cb2.set_ticklabels([_percent(v).rstrip(" %") for v in cb2.get_ticks()])
    for i, ax in enumerate(axes):
        ax.set_xscale("log")
        ax.set_xlabel(r"total distance $\tilde H_0 = \tilde h + \tilde\delta_0$ (dimensionless)")
        ax.grid(False)
        plain_log_ticks(ax.xaxis)
        if not titles:
            panel_label(ax, f"({'abc'[i]})")
    axes[0].set_ylabel(r"spin parameter $\nu = \omega_i d / v_i$ (dimensionless)")
    for ax in axes[1:]:
        ax.set_ylabel(r"spin parameter $\nu$ (dimensionless)")
    # Contour labels last, on the final layout: at the middle of each line, inside
    # the axes (not cut at its edge) and off the notes.
    r = renderer(fig)
    prop = FontProperties(size=7)
    for ax, cl, fmt in labelled:
        avoid = [t.get_window_extent(r) for t in ax.texts if t.get_bbox_patch() is not None]
        size = max(max(r.get_text_width_height_descent(fmt % v if isinstance(fmt, str) else fmt(v), prop, False)[:2])
                   for v in cl.levels) if len(cl.levels) else 0.0
        ax.clabel(cl, fmt=fmt, fontsize=7, inline=True, manual=label_points(ax, cl, 0.5 * size + 3.0, avoid))
    return fig
