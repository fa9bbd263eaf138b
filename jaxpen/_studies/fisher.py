"""The Fisher information of planned drops, and the choice of drops from it
(the machinery of `jaxpen.plan`; see `_studies.criteria` for the criteria).

Parameters are counted relatively (d log p), so every quantity is free of units.
"""

import math
import warnings

import numpy as np

from .._data.drops import Dataset, UnitWarning
from .._inference.levenberg_marquardt import levenberg_marquardt
from .._inference.objective import Evaluator, depth_and_jacobian, prepare
from .._inference.optimize import minimize
from .._inference.stats import MIX, _null_space

COLUMNS = ("group", "d", "rho", "rho_g", "phi", "h", "omega", "g")
_RIDGE = 1e-6  # added to F (in relative units, u ~ 1/s ~ 50) while the design cannot yet determine every parameter
_MAX_PASSES = 30
_LM_STEPS = 3  # Levenberg-Marquardt steps of the rival law's refit per drop added (then a full fit at the end)


def information(layout, values, law, existing, sd_old, new, noise):
    """One ODE call for the existing rows and the new drops `new` (columns), with
    the parameters `values` (P,) of `layout` (its free ones planned for).
    Returns (columns of both, depth [m] of both, information F0 (P, P) of the
    existing rows, rows U (M, P) of the new drops (u u^T each), status-valid mask
    of the new drops (M,), parameter scale (P,)); in relative units d log p."""
    free = layout.free
    n_old = existing.n if existing is not None else 0
    old = {k: (existing.group if k == "group" else existing.columns[k]) for k in COLUMNS} if n_old else None
    cols = {k: np.concatenate([old[k], new[k]]) if n_old else np.asarray(new[k]) for k in COLUMNS}
    gidx = np.searchsorted(layout.groups, cols["group"].astype(str))
    x = {k: cols[k] for k in COLUMNS if k != "group"}
    depth, J, status = depth_and_jacobian(values, x, gidx, law, layout.decay, layout.n_groups)
    Jl = J / depth[:, None]  # d log depth / d p
    valid = (status[n_old:] == 0) & np.isfinite(depth[n_old:]) & np.all(np.isfinite(Jl[n_old:]), axis=1)
    scale = np.where(values != 0, np.abs(values), 1.0)[free]
    Jr = np.where(np.isfinite(Jl), Jl, 0.0)[:, free] * scale
    R = Jr[:n_old] / sd_old[:, None] if n_old else np.zeros((0, int(free.sum())))
    return cols, depth, R.T @ R, Jr[n_old:] / noise, valid, scale


def covariance(F):
    """Covariance (P, P) from information F in relative units, NaN in the rows and
    columns of parameters in a null direction (as the fit's statistics decide)."""
    w, V = np.linalg.eigh(0.5 * (F + F.T))
    root = np.sqrt(np.clip(w, 0, None))[:, None] * V.T  # root^T root = F
    factor, null = _null_space(root)
    cov = factor @ factor.T
    bad = np.any(np.abs(null) > MIX, axis=0)
    cov[bad] = np.nan
    cov[:, bad] = np.nan
    return cov


def _update(Ainv, U):
    """For every row u of U (M, P): diag (A + u u^T)^-1 (M, P) and log det ratio (M,)."""
    V = U @ Ainv
    q = np.einsum("mp,mp->m", V, U)
    return np.diag(Ainv)[None, :] - V**2 / (1.0 + q)[:, None], np.log1p(q)


def _scores(score, Ainv, U):
    """Score (lower is better) of adding each candidate to the information A: the
    criterion's `score(diag, logq)` of the updated diag (A + u u^T)^-1 (M, P) and
    log det ratio (M,)."""
    return score(*_update(Ainv, U))


def select(score, F0, U, n, start=None):
    """Indices (n,) into U's rows that minimise the criterion `score` (see
    `_scores`): greedy (unless `start`), then exchange passes."""
    ridge = _RIDGE * np.eye(F0.shape[0])
    F = F0.copy()
    design = list(start) if start is not None else []
    if start is None:
        for _ in range(n):
            j = int(np.argmin(_scores(score, np.linalg.inv(F + ridge), U)))
            design.append(j)
            F += np.outer(U[j], U[j])
    else:
        F += U[design].T @ U[design]
    for _ in range(_MAX_PASSES):
        swapped = False
        for i in range(n):
            Fm = F - np.outer(U[design[i]], U[design[i]])
            s = _scores(score, np.linalg.inv(Fm + ridge), U)
            j = int(np.argmin(s))
            if s[j] < s[design[i]] - 1e-10 * abs(s[design[i]]):
                design[i], F, swapped = j, Fm + np.outer(U[j], U[j]), True
        if not swapped:
            break
    return design


def discriminate(truth, fixed, against, decay, cols, log_true, var, n_old, n):
    """Sequential T-optimal design (Atkinson & Fedorov): fit the law `against` to
    the true law's log depths on the existing and chosen drops, add the candidate
    where the two differ most per noise variance, repeat. cols: existing rows
    (n_old) then candidates. Returns (indices into the candidates, the expected
    likelihood-ratio statistic of the final design)."""
    with warnings.catch_warnings():  # the planner's own grid: its plausibility is the limits' business
        warnings.simplefilter("ignore", UnitWarning)
        ds = Dataset.from_columns({**{k: cols[k] for k in COLUMNS}, "delta": np.exp(log_true)}, name="plan candidates")
    problem = prepare(ds, against, decay, "depths")
    layout = problem.layout.with_fixed({k: v for k, v in fixed.items() if k in problem.layout.names})
    start = {}
    for nm, (lo, hi) in layout.ranges().items():
        if nm in truth and nm not in fixed:
            v = truth[nm]
            start[nm] = v if lo < v < hi else (0.5 * (lo + hi) if math.isfinite(hi) else lo + 1.0)
    theta, free = layout.start(start), layout.free
    rows = np.concatenate([1.0 / var[:n_old], np.zeros(ds.n - n_old)])
    design = []
    for _ in range(n):
        # a few warm-started LM steps per added drop: the rival's fit moves little
        ev = Evaluator(problem, rows, free)
        theta = levenberg_marquardt(ev, theta, max_iter=_LM_STEPS)[0]
        gap = (np.log(ev(theta).depth) - log_true)[n_old:] ** 2 / var[n_old:]
        j = int(np.argmax(gap))
        design.append(j)
        rows[n_old + j] += 1.0 / var[n_old + j]
    theta, _, _, _, ev = minimize(problem, theta, rows, free, lbfgs=False)
    return design, float(ev.r @ ev.r)
