"""The paper's stepwise fitting procedure (the baseline the joint fit replaces)."""

import math

import jax
import jax.numpy as jnp
import numpy as np

from .._inference.objective import Evaluator
from .._inference.optimize import minimize
from .._inference.stats import information, statistics
from .._runtime import cache as _cache
from .._si.api import penetration
from .records import ChiPoints


@jax.jit
def _chi_for_depth(target, Kv, Kz0, x):
    """chi such that the depth with Kz = Kz0 (1 - chi) equals target [m] (N,), by
    bisection on log(Kz / Kz0) in [-14, 7] (depth falls monotonically with Kz), on
    the closed-form depth. Also returns whether the root lies inside the bracket."""

    # The closed form is the ODE's model to ~1e-11, and only a search needs it here.
    def depth(logk):
        return penetration(x["d"], x["rho"], x["rho_g"], x["phi"], x["h"], 0.0, g=x["g"], Kv=Kv,
                           Kz0=Kz0 * jnp.exp(logk), C=0.0, method="exact", check=False).depth

    def body(_, b):
        lo, hi = b
        mid = 0.5 * (lo + hi)
        deeper = depth(mid) > target
        return jnp.where(deeper, mid, lo), jnp.where(deeper, hi, mid)

    lo, hi = jax.lax.fori_loop(0, 60, body, (jnp.full_like(target, -14.0), jnp.full_like(target, 7.0)))
    logk = 0.5 * (lo + hi)
    return 1.0 - jnp.exp(logk), (logk > -13.9) & (logk < 6.9)


def chi_per_drop(problem, Kv, Kz0, depth):
    """The chi of each spinning drop with an omega = 0 reference: the root of the
    depth at its measured ratio times the model's reference depth (the paper's
    step 2). Kv, Kz0: (n_groups,) per group; depth: (N,) model depths [m] of every drop
    (those of the reference rows are used). Returns (rows, chi, inside): the
    drops' indices, their chi, and whether the root lies inside the bracket."""
    use = problem.has_ref
    gidx = np.asarray(problem.data.group)
    target = depth[np.asarray(problem.data.ref)] * np.exp(np.log(problem.ds.columns["delta"]) - problem.log_ref)
    # host arrays, device_put: eager jax indexing and jnp.asarray would each compile;
    # through the export cache, so that a warm command does not trace this search
    args = (*jax.device_put((target[use], Kv[gidx[use]], Kz0[gidx[use]])),
            {k: np.asarray(v)[use] for k, v in problem.data.x.items()})
    chi, inside = (np.asarray(a) for a in _cache.call("stepwise chi", _chi_for_depth, {}, args, tuple))
    return np.flatnonzero(use), chi, inside


def stepwise(problem, layout, *, search="auto", progress=False):
    """The paper's procedure, for the linear law: (1) Kv, Kz0 per group on the
    omega = 0 drops; (2) chi for each spinning drop with an omega = 0 reference by a
    root solve of the depth, at the measured ratio times the model's reference;
    (3) C by least squares of chi = C nu through the origin. Its loss is evaluated
    on the problem's objective, so it compares with the joint fit's. layout: the
    problem's, with the fixed parameters. Returns the fields of a `StepwiseFit` and its records, as a dict."""
    if problem.law.name != "linear":
        raise ValueError("the stepwise procedure is the paper's, for the linear spin law only")
    if not problem.has_ref.any():
        raise ValueError("the stepwise procedure needs spinning drops with omega = 0 drops in their configuration")
    n_groups, n = layout.n_groups, problem.ds.n
    c = problem.ds.columns
    still = c["omega"] == 0
    free = layout.free & layout.per_group
    theta, its, gnorm, ok, ev1 = minimize(problem, layout.start(), still.astype(float), free, search=search,
                                          progress=progress)
    st1 = statistics(problem, ev1, theta)
    Kv, Kz0, _ = layout.split(layout.to_natural(theta))

    gidx = np.asarray(problem.data.group)
    rows, chi, inside = chi_per_drop(problem, Kv, Kz0, ev1.depth)
    excluded = [(problem.ds.row_label(i), "stepwise step 2: no chi in range reproduces this depth")
                for i in rows[~inside]]
    rows, chi = rows[inside], chi[inside]
    nu = problem.nu[rows]
    C = float(np.sum(chi * nu) / np.sum(nu**2)) if rows.size else 0.0
    dof = max(rows.size - 1, 1)
    se_C = math.sqrt(np.sum((chi - C * nu) ** 2) / dof / np.sum(nu**2)) if rows.size else math.nan
    values = np.concatenate([Kv, Kz0, [C]])
    se = np.concatenate([st1["stderr"][:2 * n_groups], [se_C]])

    notes = [] if ok else [f"the stepwise fit did not converge: its step 1 (Kv, Kz0 on the omega = 0 drops) stopped "
                           f"with |grad loss| = {gnorm:.3g} after {its['lbfgs']} L-BFGS and "
                           f"{its['levenberg_marquardt']} Levenberg-Marquardt steps; its values and standard errors "
                           "are not those of an optimum"]
    k = int(free.sum()) + 1
    C_max = float(layout.hi[0])
    if C < C_max:
        e = Evaluator(problem, np.ones(n), np.ones(layout.size, bool))(layout.to_internal(values))
        r, loss, predicted = e.r, float(e.r @ e.r), e.depth
    else:
        r = predicted = np.full(n, np.nan)
        loss = math.inf
        notes.append(f"the stepwise C = {C:.4g} gives C nu >= 1 (no stopping point) for the largest nu = "
                     f"{1 / C_max:.4g}: its loss is infinite")
    cov = np.diag(np.where(layout.free, se**2, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    return dict(values=values, stderr=se, covariance=cov, correlation=corr, loss=loss, n_points=n, n_params=k,
                converged=ok, identified=st1["identified"] and rows.size > 1, iterations=its, grad_norm=gnorm,
                reduced_chi2=loss / max(n - k, 1), residuals=r, predicted=predicted,
                predicted_stderr=np.full(n, np.nan), warnings=notes, excluded=excluded,
                chi=ChiPoints(nu, chi, gidx[rows]),
                **information(loss, n, k, problem.weighted))
