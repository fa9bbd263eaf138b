"""Statistics at an optimum: the Gauss-Newton covariance, information criteria,
delta-method prediction errors and the warnings a reader needs."""

import math
from statistics import NormalDist

import jax.numpy as jnp
import numpy as np

from .params import THETA_MAX, Layout
from .special import chi2_cdf, chi2_sf, f_1_sf

RANK_TOL = 1e-6  # singular value of the column-scaled Jacobian, relative to the largest, below
                 # which a direction of the parameters is not determined (cond(J^T J) > 1e12)
MIX = 0.1  # a parameter whose share of such a direction exceeds this is not determined
MISFIT_P = 1e-3  # a chi^2 (either tail, with a sigma column) or a score statistic less likely than
                 # this under the model gets a warning
Z95 = NormalDist().inv_cdf(0.975)  # a parameter within Z95 standard errors of 0 is not told from 0


def noise_scale(loss, n, k, weighted):
    """s^2, the factor of the Gauss-Newton covariance and of the profile threshold.
    With a sigma column, the square of the Birge ratio, max(1, chi^2 / (n - k)): the
    stated errors are scaled up where the scatter exceeds them, never down. Without
    one, the estimated variance loss / (n - k). NaN without a residual degree of
    freedom."""
    if n <= k:
        return math.nan
    s2 = loss / (n - k)
    return max(1.0, s2) if weighted else s2


def curvature_pvalue(problem, e, theta, free, n, s2):
    """p-value of the score (Lagrange-multiplier) test of the linear law against
    curvature in chi(nu): chi = C nu + b nu^2 at b = 0, whose residual direction is
    z = nu dr/dC (C -> C (1 + a nu) at a = 0). With z_perp its part orthogonal to
    the columns of the Jacobian e.J (the free parameters) and r the residuals, the
    statistic is q = (z_perp . r)^2 / |z_perp|^2. With a sigma column, q / s^2 ~
    chi^2(1) (s^2 the Birge-scaled `noise_scale`); without, the noise is estimated
    from the residuals the extended model leaves, q / ((r . r - q) / (n - k - 1)) ~
    F(1, n - k - 1), exact for a linear model at any n - k. None where the test does
    not apply: C not fitted or at its bound, z within the span of J (a single nu),
    n - k - 1 < 1 (n residuals, k free parameters), or residuals that vanish to the
    solver's precision (as for `information`)."""
    layout = problem.layout
    if (layout.law != "linear" or not free[j := layout.index("C")] or at_edge(layout, theta)[j]
            or e.r @ e.r <= n * 1e-20):
        return None
    k = int(free.sum())
    z = problem.nu * e.J[:, int(np.sum(free[:j]))]
    scale = np.linalg.norm(e.J, axis=0)
    Js = e.J / np.where(scale > 0, scale, 1.0)
    z_perp = z - Js @ np.linalg.lstsq(Js, z, rcond=None)[0]
    zz = float(z_perp @ z_perp)
    if zz <= 1e-12 * float(z @ z) or n - k - 1 < 1:
        return None
    q = float(z_perp @ e.r) ** 2 / zz
    if problem.weighted:
        return chi2_sf(q / s2, 1)
    rest = float(e.r @ e.r) - q
    return 0.0 if rest <= 0 else f_1_sf(q / (rest / (n - k - 1)), n - k - 1)


def delta_method(jac, cov):
    """Standard error of each output from its parameter gradient (rows of jac,
    (..., P)) and the parameter covariance (P, P): sqrt(g C g^T), shape (...). A
    parameter with a NaN variance is not determined: an output that depends on it
    gets NaN. numpy for numpy inputs (eager jax ops would each compile on the
    host), else jax.numpy, so the same code serves under jit."""
    xp = np if isinstance(jac, np.ndarray) and isinstance(cov, np.ndarray) else jnp
    undetermined = xp.isnan(xp.diag(cov))
    var = xp.einsum("...p,pq,...q->...", jac, xp.nan_to_num(cov), jac)
    return xp.where(xp.any((jac != 0) & undetermined, axis=-1), xp.nan, xp.sqrt(xp.maximum(var, 0.0)))


def information(loss, n, k, weighted):
    """AIC and BIC from the Gaussian log-likelihood (up to a constant): with sigma
    given, -2 log L = chi^2; without, sigma is estimated and -2 log L = n log(RSS/n),
    undefined (NaN) when the residuals vanish to the solver's precision."""
    if not weighted and loss <= n * 1e-20:
        return {"aic": math.nan, "bic": math.nan}
    m2ll = loss if weighted else n * math.log(loss / n)
    return {"aic": m2ll + 2 * k, "bic": m2ll + k * math.log(n)}


def _null_space(J):
    """(scaled covariance factor, null directions) of a Jacobian J (N, k): the
    columns are scaled to unit norm (so the test is free of units); directions with
    singular values below RANK_TOL of the largest, and all beyond N, are null.
    Returns (V_r / S_r / scale, V_null) with V_null rows (m, k) in scaled coordinates."""
    scale = np.linalg.norm(J, axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    # full matrices only when there are fewer rows than columns (the null directions
    # beyond N): U of a full SVD would be N x N
    _, S, Vt = np.linalg.svd(J / scale, full_matrices=J.shape[0] < J.shape[1])
    rank = int(np.sum(S > RANK_TOL * S[0])) if S.size and S[0] > 0 else 0
    factor = Vt[:rank].T / S[:rank] / scale[:, None]  # cov = factor factor^T (times s^2)
    return factor, Vt[rank:]


def _heights_note(problem, names):
    """Why a group's Kv and Kz0 are not separable: its omega = 0 drop heights."""
    notes = []
    for g in problem.layout.groups:
        if Layout.name("Kv", g) in names and Layout.name("Kz0", g) in names and (m := problem.still_heights(g)) <= 1:
            notes.append(f"group {g} has {'no' if m == 0 else 'only one'} omega = 0 drop height")
    return f" ({'; '.join(notes)})" if notes else ""


def statistics(problem, ev, theta):
    """Fit statistics at theta from the evaluator `ev` (its rows and free mask).

    The covariance of the natural parameters is Gauss-Newton, s^2 (J^T J)^-1 with
    s^2 the `noise_scale` (loss / (n - k) without a sigma column, the Birge ratio
    squared max(1, chi^2 / (n - k)) with one), on the directions the data determine, mapped by the delta
    method: zero rows and columns for fixed parameters, NaN for parameters the data
    do not determine (a null direction of J, or no residual degree of freedom), whose
    stderr is NaN. Returns it with standard errors, correlations, loss, counts,
    information criteria, weighted residuals, prediction errors [m], `identified`
    and warnings."""
    e = ev(theta)
    free = ev.free
    layout = problem.layout
    dnat = layout.to_natural(theta, slope=True)[1][free]
    n, k = int(np.sum(ev.rows > 0)), int(free.sum())
    rss = float(e.r @ e.r)
    names = [nm for nm, f in zip(layout.names, free) if f]
    notes = []
    factor, null = _null_space(e.J)
    s2 = noise_scale(rss, n, k, problem.weighted)
    cov_t = factor @ factor.T * s2
    undetermined = np.any(np.abs(null) > MIX, axis=0) | (n <= k) | _runaway(layout, theta)[free]
    for v in null:
        combo = [nm for nm, x in zip(names, v) if abs(x) > MIX]
        notes.append(f"not determined by these data: {' and '.join(combo) if len(combo) < 3 else ', '.join(combo)}"
                     + (" (only their combination is)" if len(combo) > 1 else "") + _heights_note(problem, combo)
                     + ("; their standard errors are undetermined: fix one, or add drops that separate them"
                        if len(combo) > 1 else "; its standard error is undetermined: fix it, or add drops that "
                        "determine it"))
    if n == k:
        notes.append(f"{n} drops for {k} free parameters: no residual degree of freedom, so no standard error")
    cov_t[undetermined] = np.nan
    cov_t[:, undetermined] = np.nan
    cov = np.zeros((len(theta), len(theta)))
    cov[np.ix_(free, free)] = dnat[:, None] * cov_t * dnat[None, :]
    se = np.where(free, np.sqrt(np.diag(cov)), np.nan)
    # a parameter at a bound has no meaningful standard error, and neither does any
    # parameter of a fit whose residuals vanish (no noise scale): none is ever 0
    if free.any() and np.all(se[free] == 0):
        notes.append("the residuals vanish: there is no noise scale, so no standard error")
    se = np.where(at_edge(layout, theta) | (se == 0), np.nan, se)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    info = information(rss, n, k, problem.weighted)
    notes += _scale_notes(problem, rss, n, k)
    if not problem.weighted and not np.isfinite(info["aic"]):
        notes.append("the residuals vanish (to the solver's precision): without a sigma column the likelihood, "
                     "and so AIC and BIC, are undefined")
    values = layout.to_natural(theta)
    if "C" in layout.names and free[jC := layout.index("C")] and np.isfinite(se[jC]) and abs(values[jC]) < Z95 * se[jC]:
        notes.append(f"C = {values[jC]:.3g} +- {se[jC]:.2g} is not distinguishable from zero (its 95 % interval, "
                     f"C +- {Z95:.2f} stderr, contains 0): these data do not detect the effect of spin")
    if (p := curvature_pvalue(problem, e, theta, free, n, s2)) is not None and p < MISFIT_P:
        misfit = ("the linear law misfits the spin dependence: the score test for curvature in chi(nu) (chi = C nu "
                  f"+ b nu^2 against b = 0) gives p = {p:.2g}; try spin_law=\"saturating\" (or jaxpen.compare)")
        at = [i for i, w in enumerate(notes) if w.startswith("the model does not describe")]
        if at:  # the chi^2 misfit, located
            notes[at[0]] += "; " + misfit
        else:
            notes.append(misfit)
    return dict(covariance=cov, stderr=se, correlation=corr, loss=rss, n_points=n, n_params=k,
                reduced_chi2=rss / (n - k) if n > k else math.nan, residuals=e.r, predicted=e.depth,
                predicted_stderr=e.depth * np.asarray(delta_method(e.J_logd, cov_t)), identified=not undetermined.any(),
                warnings=notes + bound_notes(problem, theta, free), **info)


def _scale_notes(problem, rss, n, k):
    """With a sigma column, a warning for a chi^2 in either tail beyond MISFIT_P:
    a misfit (the errors then scaled up by the Birge ratio), or a fit too good for
    the stated errors (the errors then kept, never scaled down)."""
    if not problem.weighted or n <= k:
        return []
    dof, red = n - k, rss / (n - k)
    if (p := chi2_sf(rss, dof)) < MISFIT_P:
        return [f"the model does not describe the data within their stated errors: chi^2 = {rss:.4g} for {dof} "
                f"degrees of freedom (reduced chi^2 {red:.3g}, p = {p:.2g}); the standard errors and profile "
                f"intervals are scaled up by the Birge ratio sqrt(reduced chi^2) = {math.sqrt(red):.3g}, but try "
                "the other spin laws (jaxpen.compare) and check the sigma column"]
    if (p := chi2_cdf(rss, dof)) < MISFIT_P:
        return [f"the fit is better than its stated errors allow: chi^2 = {rss:.4g} for {dof} degrees of freedom "
                f"(reduced chi^2 {red:.3g}, P(chi^2 <= {rss:.4g}) = {p:.2g}): the sigma column looks overstated "
                "(or the drops are not independent); the standard errors and profile intervals are those of the "
                "stated sigmas, not scaled down"]
    return []


def _runaway(layout, theta):
    """(P,) bool: Kv or Kz0 driven to the end of the parametrisation (|log K| near
    THETA_MAX, i.e. K below 1e-15 or above 1e15): no data determine such a value."""
    return layout.per_group & (np.abs(theta) > THETA_MAX - 5)


def at_edge(layout, theta):
    """(P,) bool: a shared parameter within e^-10 (relative to its range) of a
    finite bound, or within e^-15 of its lower bound on a half line."""
    edge = np.zeros(layout.size, bool)
    t = theta[2 * layout.n_groups:]
    edge[2 * layout.n_groups:] = np.where(np.isfinite(layout.hi), np.abs(t) > 10, t < -15)
    return edge


def bound_notes(problem, theta, free):
    """A warning for each free parameter pushed to the edge of its range."""
    layout = problem.layout
    values = layout.to_natural(theta)
    notes = [f"{layout.names[j]} = {values[j]:.3g} runs off to {'zero' if theta[j] < 0 else 'infinity'}: the "
             "data push it out of any physical range (is a group's Kv and Kz0 separable with its drops?), so its "
             "standard error is undetermined" for j in np.flatnonzero(_runaway(layout, theta) & free)]
    why = {"linear": " (the linear law needs C nu < 1 for every drop)"}.get(layout.law, "")
    edge = at_edge(layout, theta)
    for name, lo, hi in zip(layout.shared, layout.lo, layout.hi):
        j = layout.index(name)
        if free[j] and edge[j]:
            notes.append(f"{name} = {values[j]:.3g} sits at the edge of its allowed range "
                         f"({float(lo):.4g}, {float(hi):.4g}){why}: the data push it to its bound"
                         + (" (no measurable spin decay)" if name == "tau" else "")
                         + "; a standard error at a bound is not meaningful (see the profile interval)")
    return notes
