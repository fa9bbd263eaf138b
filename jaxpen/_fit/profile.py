"""Profile-likelihood intervals of a fit's parameters.

The profile of a parameter p is the least loss with p held at each value and every
other free parameter re-optimised. Its interval at `level` is where the profile
rises less than a threshold above the optimum, on the fit's own noise scale s^2
(`_inference.stats.noise_scale`, the scale its standard errors use):

- with a sigma column: loss - loss_min <= s^2 chi2_1(level), s^2 = max(1, chi^2 /
  (n - k)) (the likelihood-ratio interval, scaled up by the Birge ratio where the
  scatter exceeds the stated errors, never down; for a quadratic profile it is
  value +- z stderr);
- without one (sigma estimated from the residuals): loss - loss_min <= s^2 F(level;
  1, n - k), s^2 = loss / (n - k), the F-based interval that accounts for the
  estimated scale.

A profile point below the fit's loss means the fit was not at its optimum: the
optimum is refitted from there (every free parameter), the interval is that of
the better optimum, and the `Profile`'s warnings say so.

An end that the profile never reaches before the parameter's bound (0 for Kv, Kz0
and tau, chi_max = 1, or the linear law's C nu < 1), or before the model is no
longer defined (an infinite loss, as where chi_max rounds to 1), is that bound,
flagged open.

The refits run on the fit's own compiled kernel, with its Levenberg-Marquardt, each
warm-started from the last point of the walk away from the optimum (its first
step from the fit's covariance, exact for a quadratic profile): a point takes a
few kernel calls, and nothing new is compiled.
"""

import dataclasses
import math
import warnings
from typing import NamedTuple

import numpy as np

from .._inference.levenberg_marquardt import levenberg_marquardt
from .._inference.objective import Evaluator
from .._inference.optimize import minimize
from .._inference.params import THETA_MAX
from .._inference.special import chi2_1_ppf, f_1_ppf
from .._inference.stats import at_edge, noise_scale, statistics
from .._runtime.progress import bar
from .records import records

_GROWTH = 1.2  # the walk's steps in theta, in standard errors: 0.5, 1, ..., 3, then 20 % longer each


def _steps():
    k = 0.5
    while True:
        yield k
        k = k + 0.5 if k < 3.0 else k * _GROWTH
_REFINE = 8  # at most this many refits onto the threshold once it is bracketed,
_RISE_TOL = 0.01  # until a refit's rise is within 1 % of it (the end then from the last bracket)
# A profile point this far below the fit's loss (relative to the threshold) shows the
# fit short of its optimum; a dip smaller than this moves the interval's ends by
# about a millionth of its half-width, below what the refits resolve.
_DIP = 1e-6


class Interval(NamedTuple):
    """A confidence interval [low, high] in the parameter's natural units; open_low
    / open_high: the data do not bound that end, which is the parameter's bound."""

    low: float
    high: float
    open_low: bool
    open_high: bool

    def __str__(self):
        fmt = lambda v, op: (f"{v:.5g}" if math.isfinite(v) else ("inf" if v > 0 else "-inf")) + ("*" if op else "")
        return f"[{fmt(self.low, self.open_low)}, {fmt(self.high, self.open_high)}]"

    def __repr__(self):
        opened = [n for n, op in (("open_low", self.open_low), ("open_high", self.open_high)) if op]
        return f"Interval({self.low:.6g}, {self.high:.6g}{''.join(', ' + n for n in opened)})"


class Profile(NamedTuple):
    """The profile of one parameter (`JointFit.profile`).

    name; values (m,): the parameter's values [natural units], sorted;
    delta_loss (m,): the least loss there minus the fit's; converged (m,): the refit
    at each value converged; threshold: the rise that bounds the interval; level;
    interval: the `Interval`; value: the fitted value; method: "chi2" (sigma given)
    or "F" (sigma estimated); warnings: what the reader must know (a profile that
    found a better optimum than the fit's, which it is then about: value,
    delta_loss and interval)."""

    name: str
    values: np.ndarray
    delta_loss: np.ndarray
    converged: np.ndarray
    threshold: float
    level: float
    interval: Interval
    value: float
    method: str
    warnings: tuple = ()

    def figure(self, titles=False):
        """The profile against the parameter, with the threshold and the interval
        (a matplotlib `Figure`, made without pyplot); titles: a title."""
        import matplotlib

        from .._files.style import STYLE, legend, math_name, new_figure

        name = math_name(self.name)
        with matplotlib.rc_context(STYLE):
            fig, ax = new_figure(figsize=(4.6, 3.4))
            ok = self.converged
            handles = ax.plot(self.values, self.delta_loss, color="k", lw=1.3, zorder=2,
                              label=r"profile: least $\Delta$loss, the others refitted")
            if (~ok).any():
                handles.append(ax.scatter(self.values[~ok], self.delta_loss[~ok], marker="x", color="C3", zorder=3,
                                          label="refit not converged"))
            how = {"chi2": r"$\chi^2_1$", "F": r"$F_{1,\,n-k}$"}.get(self.method, self.method)
            handles.append(ax.axhline(self.threshold, color="0.4", ls="--", lw=0.9,
                                      label=f"threshold ({100 * self.level:g} %, {how})"))
            lo, hi = self.interval.low, self.interval.high
            shown = [v for v in (lo, hi) if math.isfinite(v)]
            op_any = self.interval.open_low or self.interval.open_high
            for v, op in ((lo, self.interval.open_low), (hi, self.interval.open_high)):
                if math.isfinite(v):
                    ax.axvline(v, color="C0", ls=":" if op else "-", lw=0.9)
            if len(shown) == 2:
                handles.append(ax.axvspan(lo, hi, color="C0", alpha=0.12, lw=0,
                                          label=f"{100 * self.level:g} % interval {self.interval}"
                                          + (" (*: open, the bound)" if op_any else "")))
            handles.append(ax.axvline(self.value, color="C1", lw=0.9, label=f"fit: {name} = {self.value:.5g}"))
            ax.set_xlabel(name)
            ax.set_ylabel(r"$\Delta$loss (loss $-$ its minimum)")
            ax.set_ylim(bottom=min(0.0, float(np.nanmin(self.delta_loss))), top=3.0 * self.threshold)
            if titles:
                ax.set_title(f"Profile of {name}")
            legend(ax, handles, fontsize=7, locs=("upper center", "upper left", "upper right"))
        return fig


def intervals(result, names, level, progress):
    """{name: `Interval`} of each name's profile (`JointFit.profile`, kept on the
    result), with a progress bar counting the profiles."""
    out = {}
    with bar(len(names), "jaxpen profiles", progress, unit="profile") as shown:
        for n in names:
            out[n] = result.profile(n, level=level).interval
            shown.update(1)
    return out


def threshold(result, level):
    """(rise of the loss that bounds a `level` interval, "chi2" or "F")."""
    if not 0 < level < 1:
        raise ValueError(f"level = {level!r} must be in (0, 1), e.g. 0.95")
    dof = result.n_points - result.n_params
    if dof <= 0:
        return math.nan, "none"
    s2 = noise_scale(result.loss, result.n_points, result.n_params, result.weighted)
    if result.weighted:
        return s2 * chi2_1_ppf(level), "chi2"
    return s2 * f_1_ppf(level, dof), "F"


def profile(result, name, level=0.95):
    """The `Profile` of parameter `name` of a `JointFit`. Where a point of
    the profile lies below the fit's loss (by more than _DIP of the threshold), the
    fit was short of its optimum: every free parameter is refitted from that point,
    and the profile is that of the better optimum, with a warning (in
    `Profile.warnings` and through `warnings.warn`)."""
    prof, lowest = _walk(result, name, level)
    dip = -float(prof.delta_loss.min())
    if dip <= _DIP * prof.threshold:
        return prof
    better = _refit(result, lowest)
    prof, _ = _walk(better, name, level)
    note = (f"the profile of {name} went {dip:.3g} below the fit's loss ({result.loss:.6g}): the fit was not at "
            f"its optimum. Refitted from the profile's lowest point (every free parameter): loss {better.loss:.6g}, "
            f"{name} = {better.value(name):.5g} (the fit's {result.value(name):.5g})"
            + ("" if better.converged else ", not converged either")
            + "; the profile and its interval are about that optimum: refit the data (e.g. start from these values)")
    warnings.warn(note, UserWarning, stacklevel=3)
    return prof._replace(warnings=prof.warnings + (note,))


def _refit(result, theta):
    """`result` refitted (Levenberg-Marquardt over its free parameters) from theta:
    the fit's own minimiser and statistics, as `jaxpen.fit` runs them."""
    problem, layout = result.problem, result.layout
    theta, its, gnorm, ok, ev = minimize(problem, theta, np.ones(problem.ds.n), layout.free, lbfgs=False)
    st = statistics(problem, ev, theta)
    st.pop("warnings")
    better = dataclasses.replace(result, **records(dict(st, values=layout.to_natural(theta), converged=ok,
                                                        iterations=its, grad_norm=gnorm)))
    better._caches["problem"] = problem  # the same prepared data
    return better


def _walk(result, name, level):
    """(the `Profile` of `name` about `result`'s values, theta of its lowest point)."""
    layout = result.layout
    j = layout.index(name)
    if not layout.free[j]:
        raise ValueError(f"{name} was not fitted (fixed, or a spin parameter of data without spin): no profile")
    thr, method = threshold(result, level)
    if not math.isfinite(thr):
        raise ValueError(f"{result.n_points} points for {result.n_params} free parameters: no residual degree of "
                         "freedom, so no interval")
    problem = result.problem
    free = layout.free.copy()
    free[j] = False
    ev = Evaluator(problem, np.ones(problem.ds.n), free)
    theta_hat = layout.to_internal(result.values)
    slope = layout.to_natural(theta_hat, slope=True)[1]
    with np.errstate(invalid="ignore", divide="ignore"):
        cov_t = result.covariance / np.outer(slope, slope)  # the covariance of theta
    var = cov_t[j, j] if np.isfinite(cov_t[j, j]) and cov_t[j, j] > 0 else math.nan
    # the walk's unit: the stderr in theta, at most 1 (a first step of half a wide
    # stderr would leap across the whole profile)
    sd = min(math.sqrt(var), 1.0) if math.isfinite(var) else 1.0
    # d theta_others / d theta_j along the quadratic profile, for the warm starts;
    # none for a parameter at a bound, whose theta-covariance is meaningless there
    usable = np.isfinite(cov_t[:, j]) & free & ~at_edge(layout, theta_hat) & math.isfinite(var)
    shift = np.where(usable, cov_t[:, j], 0.0) / (var if math.isfinite(var) else 1.0)

    def refit(start, tj):
        """The others refitted with theta_j = tj, the others inside their bounds:
        (theta, loss rise, converged). From `start` moved along the fit's covariance
        and, where that rises above the threshold, from `start` itself too (a warm
        start far off can end in a poor local minimum): the lower loss."""
        nonlocal lowest
        best = None
        for move in (shift, 0.0):
            theta = start + move * (tj - start[j])
            theta[j] = tj
            theta = layout.clamp(np.clip(theta, -THETA_MAX, THETA_MAX), keep=j)  # others free to leave a bound
            theta, _, ok = levenberg_marquardt(ev, theta)
            rise = ev.loss(theta) - result.loss
            if best is None or rise < best[1]:
                best = (theta, rise, ok)
            if best[1] <= thr:
                break
        if best[1] < lowest[0]:
            lowest = (best[1], best[0])
        return best

    points = [(theta_hat[j], 0.0, True)]
    lowest = (0.0, theta_hat)  # (rise, theta) of the lowest point
    ends = []
    for sign in (-1.0, 1.0):
        # the bracket's ends as (theta_j, rise, theta): the last point inside, the first beyond
        inside, crossed, at_bound = (theta_hat[j], 0.0, theta_hat), None, False
        for k in _steps():  # until the rise crosses the threshold, or the bound
            tj = theta_hat[j] + sign * k * sd
            if abs(tj) >= THETA_MAX:
                tj, at_bound = math.copysign(THETA_MAX, sign), True
            theta, rise, ok = refit(inside[2], tj)
            if not math.isfinite(rise):  # no model there: within rounding of a finite bound (chi_max = 1.0)
                break
            points.append((tj, rise, ok))
            if rise > thr:
                crossed = (tj, rise, theta)
                break
            inside = (tj, rise, theta)
            if at_bound:
                break
        if crossed is None:  # the rise stays below the threshold up to the bound
            ends.append((inside[0], True))
            continue
        for _ in range(_REFINE):  # regula falsi on the signed root of the rise, near linear in theta
            ta, tb = inside[0], crossed[0]
            tm = min(max(_crossing(inside, crossed, thr), min(ta, tb) + 0.05 * abs(tb - ta)),
                     max(ta, tb) - 0.05 * abs(tb - ta))
            theta, rise, ok = refit(inside[2], tm)  # from the bracket's inside end, the nearer good start
            points.append((tm, rise, ok))
            if rise > thr:
                crossed = (tm, rise, theta)
            else:
                inside = (tm, rise, theta)
            if abs(rise - thr) <= _RISE_TOL * thr:
                break
        ends.append((_crossing(inside, crossed, thr), False))  # from the last, narrowest bracket
    (t_lo, open_lo), (t_hi, open_hi) = ends
    lo, hi = _natural(layout, j, theta_hat, t_lo), _natural(layout, j, theta_hat, t_hi)
    if open_lo:
        lo = layout.ranges()[name][0]
    if open_hi:
        hi = layout.ranges()[name][1]
    points.sort()
    t, dl, ok = (np.array(a) for a in zip(*points))
    values = np.array([_natural(layout, j, theta_hat, v) for v in t])
    return Profile(name, values, dl, ok.astype(bool), thr, level, Interval(float(lo), float(hi), open_lo, open_hi),
                   float(result.values[j]), method), lowest[1]


def _crossing(inside, crossed, thr):
    """theta_j where the rise reaches thr, between the bracket's ends (theta_j, rise,
    theta), linear in the signed root of the rise (exact for a quadratic profile)."""
    (ta, da, _), (tb, db, _) = inside, crossed
    ra, rb = math.sqrt(max(da, 0.0)), math.sqrt(db)
    return ta + (math.sqrt(thr) - ra) / (rb - ra) * (tb - ta)


def _natural(layout, j, theta, tj):
    t = theta.copy()
    t[j] = tj
    return float(layout.to_natural(t)[j])
