"""Statistics at an optimum: the Gauss-Newton covariance, information criteria,
delta-method prediction errors and the warnings a reader needs."""

import math

import jax
import jax.numpy as jnp
import numpy as np

from ._objective import _to_natural, natural_values

COND_MAX = 1e12  # cond(J^T J) above which the covariance is reported as unreliable


def delta_method(jac, cov):
    """Standard error of each output from its parameter gradient (rows of jac, (N, P))
    and the parameter covariance (P, P): sqrt(g_i C g_i^T), shape (N,)."""
    return np.sqrt(np.maximum(np.einsum("ip,pq,iq->i", jac, cov, jac), 0.0))


def information(loss, n, k, weighted):
    """AIC and BIC from the Gaussian log-likelihood (up to a constant): with sigma
    given, -2 log L = chi^2; without, sigma is estimated and -2 log L = n log(RSS/n)."""
    m2ll = loss if weighted else n * math.log(max(loss, 1e-300) / n)
    return {"aic": m2ll + 2 * k, "bic": m2ll + k * math.log(n)}


def statistics(problem, ev, theta):
    """Fit statistics at theta from the evaluator `ev` (its rows and free mask):
    the covariance of the natural parameters (Gauss-Newton s^2 (J^T J)^-1 with
    s^2 = loss / (n - k), mapped by the delta method; NaN rows and columns for
    parameters that are not free), standard errors, correlations, loss, counts,
    information criteria, weighted residuals, prediction errors [m] and warnings."""
    e = ev(theta)
    free, G = ev.free, len(problem.groups)
    dnat = np.asarray(jax.jacfwd(lambda t: jnp.concatenate(_to_natural(t, G, problem.data.lo, problem.data.hi)))(
        jnp.asarray(theta)))
    dnat = np.diag(dnat)[free]  # the map theta -> natural is elementwise
    n, k = int(np.sum(np.asarray(ev.args[1]) > 0)), int(free.sum())
    rss = float(e.r @ e.r)
    dof = max(n - k, 1)
    notes = []
    JTJ = e.J.T @ e.J
    cond = np.linalg.cond(JTJ) if k else 1.0
    if not np.isfinite(cond) or cond > COND_MAX:
        notes.append(f"the covariance is singular or ill-conditioned (cond(J^T J) = {cond:.2e}): "
                     "some parameters are not determined by these data and their standard errors are not reliable")
    cov_t = np.linalg.pinv(JTJ) * rss / dof
    cov = np.full((len(theta), len(theta)), np.nan)
    cov[np.ix_(free, free)] = dnat[:, None] * cov_t * dnat[None, :]
    se = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    return dict(covariance=cov, stderr=se, correlation=corr, loss=rss, n_points=n, n_params=k,
                reduced_chi2=rss / dof, residuals=e.r, predicted=e.depth,
                predicted_stderr=e.depth * delta_method(e.J_logd, cov_t),
                warnings=notes + bound_notes(problem, theta, free),
                **information(rss, n, k, problem.weighted))


def bound_notes(problem, theta, free):
    """A warning for each free spin parameter pushed to the edge of its range."""
    G = len(problem.groups)
    notes = []
    why = {"linear": " (the linear law needs C nu < 1 for every drop)"}.get(problem.law.name, "")
    for i, name in enumerate(problem.names[2 * G:]):
        j = 2 * G + i
        at_edge = abs(theta[j]) > 10 if np.isfinite(float(problem.data.hi[i])) else theta[j] < -15
        if free[j] and at_edge:
            lo, hi = float(problem.data.lo[i]), float(problem.data.hi[i])
            notes.append(f"{name} = {natural_values(problem, theta)[j]:.3g} sits at the edge of its allowed range "
                         f"({lo:.4g}, {hi:.4g}){why}: the data push it to its bound"
                         + (" (no measurable spin decay)" if name == "tau" else "")
                         + ", and the standard error of a parameter at a bound is not meaningful")
    return notes
