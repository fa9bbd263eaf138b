"""The plain-text summary of a `Posterior`."""

import numpy as np

from .._inference.priors import NOISE
from .report import num


def summary(post, level=0.95):
    """The readable summary of a `Posterior` (a string); see `Posterior.summary`."""
    fit = post.fit
    info = post.info
    w = max(len(n) for n in post.names) + 2
    pct = f"{100 * level:.3g}% interval"
    noise = ("noise: the standard deviation of a residual, in units of the stated errors (sigma column)"
             if fit.weighted else "noise: the relative scatter of the depths (no sigma column)")
    out = [f"jaxpen posterior of {fit.data.path}",
           f"  spin law: {fit.spin_law}" + (" with spin decay" if fit.decay else "")
           + f"; objective: {fit.objective}; the fit's likelihood with a free noise scale",
           f"  NUTS (blackjax): {post.chains} chains x {post.draws} draws after {info['warmup']} warm-up steps "
           f"(window adaptation to a mean acceptance of {info.get('target_accept', 0.8):g}, dense mass matrix), "
           "started from the fit",
           "",
           f"  {'parameter':<{w}}{'median':>11}{'mean':>11}{'sd':>11}{pct:>26}{'R-hat':>8}{'ESS':>7}{'tail':>7}"
           f"{'fit +- stderr':>24}"]
    for name in post.names:
        v = post.samples[name].ravel()
        lo, hi = post.interval(name, level)
        if name == NOISE:
            fitted = "-" if not np.isfinite(fit.residual_scatter) else f"{num(fit.residual_scatter, '{:.4g}')}"
        else:
            p = fit.params[name]
            fitted = f"{num(p.value, '{:.4g}')} +- {num(p.stderr, '{:.2g}')}"
        out.append(f"  {name:<{w}}{num(np.median(v)):>11}{num(v.mean()):>11}{num(v.std()):>11}"
                   f"{'[' + num(lo) + ', ' + num(hi) + ']':>26}{num(post.rhat[name], '{:.3f}'):>8}"
                   f"{num(post.ess[name], '{:.0f}'):>7}{num(post.ess_tail[name], '{:.0f}'):>7}{fitted:>24}")
    out += [f"  {noise}"] + _at_bounds(post, level)
    out += ["", "Priors (on the natural scale unless internal):"]
    out += [f"  {n:<{w}}~ {p}" for n, p in post.priors.items()]
    steps = np.asarray(info["steps"])
    sizes = np.asarray(info["step_size"])
    out += ["", "Sampler:",
            f"  {int(np.sum(info['divergent']))} divergent transitions; {steps.mean():.1f} leapfrog steps per draw; "
            f"step sizes {sizes.min():.3g}-{sizes.max():.3g}; acceptance {np.mean(info['acceptance']):.2f}; "
            f"{info['seconds']:.2f} s (compiling included, where a program was new)"]
    out += ["", "Warnings:"] + ([f"  - {x}" for x in post.warnings] or ["  none"])
    out += ["", "The fit's warnings:"] + ([f"  - {x}" for x in fit.warnings] or ["  none"])
    return "\n".join(out)


def _at_bounds(post, level):
    """A line per parameter of a finite range whose draws pile against one of its
    bounds (its HPD interval ends within 1 % of the range from it): the HPD
    interval, which runs to the bound where the equal-tailed one stops short."""
    out = []
    for name, (lo, hi) in post.fit.layout.ranges().items():
        if name not in post.names:
            continue
        a, b = post.interval(name, level, kind="hpd")
        near = 0.01 * (hi - lo)  # within 1 % of the range: the HPD interval reaches the bound
        for bound, end, sign, other in ((hi, b, ">", a), (lo, a, "<", b)):
            if np.isfinite(bound) and np.isfinite(near) and abs(end - bound) < near:
                out.append(f"  {name}: the draws pile against its bound {bound:g}; the {100 * level:.3g}% "
                           f"highest-density interval is [{num(a)}, {num(b)}]: {name} {sign} {num(other)} "
                           f"(one-sided, {100 * level:.3g}%)")
    return out
