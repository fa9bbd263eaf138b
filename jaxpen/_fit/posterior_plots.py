"""Figures of a `Posterior`: a corner plot (the marginals and every pair) and the
chains' traces, for a paper (no titles, parameter names in math type)."""

import matplotlib

from .._files.style import STYLE, color, math_name, new_figure
from .._inference.priors import NOISE


def _label(name):
    return "noise" if name == NOISE else math_name(name)


def corner(post, level=0.95):
    """The corner figure: each parameter's histogram with its median and credible
    interval (dashed) and the fit's value (a red line); below, each pair's draws."""
    names = post.names
    K = len(names)
    fit = post.fit
    with matplotlib.rc_context(STYLE):
        fig, axes = new_figure(K, K, figsize=(1.7 * K + 0.6, 1.7 * K + 0.4), squeeze=False)
        flat = {n: post.samples[n].ravel() for n in names}
        for i, ni in enumerate(names):
            for j, nj in enumerate(names):
                ax = axes[i, j]
                if j > i:
                    ax.set_visible(False)
                    continue
                if i == j:
                    ax.hist(flat[ni], bins=40, color=color(0), alpha=0.7, density=True)
                    for q in post.interval(ni, level):
                        ax.axvline(q, color="0.2", ls="--", lw=0.8)
                    ax.axvline(post.median(ni), color="0.2", lw=1.0)
                    if ni != NOISE:
                        ax.axvline(fit.value(ni), color=color(1), lw=1.0)
                    ax.set_yticks([])
                else:
                    ax.plot(flat[nj], flat[ni], ".", ms=1.0, alpha=0.25, color=color(0), rasterized=True)
                    if NOISE not in (ni, nj):
                        ax.plot(fit.value(nj), fit.value(ni), "+", color=color(1), ms=7, mew=1.2)
                if i == K - 1:
                    ax.set_xlabel(_label(nj))
                else:
                    ax.set_xticklabels([])
                if j == 0 and i > 0:
                    ax.set_ylabel(_label(ni))
                elif j > 0:
                    ax.set_yticklabels([])
                ax.tick_params(labelsize=7)
                for lab in ax.get_xticklabels():
                    lab.set_rotation(45)
        fig.text(0.99, 0.99, f"solid: median; dashed: {100 * level:.3g}% credible interval;\nred: the fit's value",
                 ha="right", va="top", fontsize=8)
    return fig


def trace(post):
    """The trace figure: each parameter's draws against the draw number, one
    colour per chain, after warm-up."""
    names = post.names
    with matplotlib.rc_context(STYLE):
        fig, axes = new_figure(len(names), 1, figsize=(6.5, 1.3 * len(names) + 0.5), squeeze=False, sharex=True)
        for ax, name in zip(axes[:, 0], names):
            for c in range(post.chains):
                ax.plot(post.samples[name][c], lw=0.4, color=color(c), alpha=0.8)
            ax.set_ylabel(_label(name))
            ax.text(1.0, 1.0, f"R-hat {post.rhat[name]:.3f}, ESS {post.ess[name]:.0f} (tail {post.ess_tail[name]:.0f})",
                    transform=ax.transAxes, ha="right", va="bottom", fontsize=7.5)
        axes[-1, 0].set_xlabel(f"draw (after {post.info['warmup']} warm-up steps), one colour per chain")
    return fig
