"""Fitting Kv, Kz(0) (per group) and the spin law's parameters (shared) to data.

Objective (documented in the README): one residual per measured drop,

    omega = 0, or no omega = 0 reference:  r = [log d_pred - log d_meas] / s
    omega != 0 with a reference:           r = [log(d_pred / d0_pred) - log(d_meas / d0_meas)] / s

where d0 is the omega = 0 depth of the same configuration (d, rho, rho_g, phi, h,
group): the model's for d0_pred, the geometric mean of the measured omega = 0 rows
for d0_meas. s is the relative uncertainty (sigma / delta, combined in quadrature
with the reference's for a ratio), or 1 without a sigma column. loss = sum r^2.

Parameters are fitted as unconstrained theta: log Kv, log Kz0 per group, and each
spin parameter mapped onto the interval its law allows (a logistic map, or exp for
a half line), so every iterate is a valid model: no clipping, no NaN.
"""

import math
import time
from dataclasses import dataclass, field
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._api import CHUNK, penetration
from ._data import Dataset, configuration_keys
from ._spin import get_spin_law


class FitData(NamedTuple):
    """Arrays of one data set, shaped for the residuals (N drops).

    x: drop inputs (N,). group: (N,) group index. ref: (N,) index of an omega = 0
    drop of the same configuration (a ratio row's model reference; the row itself
    elsewhere). log_meas, log_ref: (N,) log measured depth and log measured
    reference depth (0 where none). is_ratio: (N,) bool. weight: (N,) 1/s.
    lo, hi: bounds of the spin parameters.
    """

    x: dict
    group: jnp.ndarray
    ref: jnp.ndarray
    log_meas: jnp.ndarray
    log_ref: jnp.ndarray
    is_ratio: jnp.ndarray
    weight: jnp.ndarray
    lo: jnp.ndarray
    hi: jnp.ndarray


@dataclass
class Problem:
    """A data set prepared for a spin law: the arrays, the labels, the layout of theta."""

    ds: Dataset
    law: object
    groups: list
    data: FitData
    nu: np.ndarray
    names: list  # parameter names in theta order, e.g. "Kv[dem]", "C"
    spin_free: bool  # False when no drop spins: the spin parameters are then not fitted
    decay: bool = False  # spin decay: one more shared parameter, tau, after the law's
    ref_matrix: np.ndarray | None = None  # (N, N): log_ref = ref_matrix @ log_meas
    rel: np.ndarray | None = None  # (N,) relative measurement error sigma / delta (1 without sigma)


def prepare(ds, spin_law="linear", decay=False):
    """Build the `Problem` for a `Dataset`, a spin law, and whether the spin decays
    (then the dimensionless torque stress tau >= 0 is fitted too)."""
    law = get_spin_law(spin_law)
    c = ds.columns
    groups = sorted(set(ds.group.tolist()))
    gidx = np.array([groups.index(g) for g in ds.group])
    spins = c["omega"] != 0
    nu = np.where(c["h"] > 0, np.abs(c["omega"]) * c["d"] / np.sqrt(2 * c["g"] * np.where(c["h"] > 0, c["h"], 1.0)), 0.0)
    nu_max = float(nu.max()) if spins.any() else 1.0
    bounds = law.bounds(nu_max)
    if decay:
        bounds = {**bounds, "tau": (0.0, float("inf"))}
    spin_names = list(law.params) + (["tau"] if decay else [])
    lo = np.array([bounds[p][0] for p in spin_names], float)
    hi = np.array([bounds[p][1] for p in spin_names], float)

    rel = np.ones(ds.n) if c["sigma"] is None else c["sigma"] / c["delta"]
    log_meas = np.log(c["delta"])
    keys = configuration_keys(ds)
    log_ref = np.zeros(ds.n)
    var_ref = np.zeros(ds.n)
    is_ratio = np.zeros(ds.n, bool)
    ref_matrix = np.zeros((ds.n, ds.n))
    ref_index = np.arange(ds.n)
    for k in np.unique(keys[spins]):
        ref = (keys == k) & ~spins
        if ref.any():
            rows = (keys == k) & spins
            ref_matrix[np.ix_(rows, ref)] = 1.0 / ref.sum()
            ref_index[rows] = np.flatnonzero(ref)[0]  # the model's delta0 is the same for all of them
            log_ref[rows] = log_meas[ref].mean()
            var_ref[rows] = (rel[ref] ** 2).mean() / ref.sum()
            is_ratio[rows] = True
    s = np.sqrt(rel**2 + np.where(is_ratio, var_ref, 0.0)) if c["sigma"] is not None else np.ones(ds.n)

    x = {k: jnp.asarray(c[k]) for k in ("d", "rho", "rho_g", "phi", "h", "omega", "g")}
    data = FitData(x, jnp.asarray(gidx), jnp.asarray(ref_index), jnp.asarray(log_meas), jnp.asarray(log_ref),
                   jnp.asarray(is_ratio), jnp.asarray(1.0 / s), jnp.asarray(lo), jnp.asarray(hi))
    names = [f"Kv[{g}]" for g in groups] + [f"Kz0[{g}]" for g in groups] + spin_names
    return Problem(ds, law, groups, data, nu, names, bool(spins.any()), decay, ref_matrix, rel)


# ---- parameter maps -------------------------------------------------------------

THETA_MAX = 40.0  # |theta| bound: parameters within e^-40..e^40 (or that close to a bound)


def _to_natural(theta, n_groups, lo, hi):
    """theta -> (Kv[G], Kz0[G], spin[P]) with Kv, Kz0 > 0 and lo < spin < hi."""
    Kv = jnp.exp(theta[:n_groups])
    Kz0 = jnp.exp(theta[n_groups:2 * n_groups])
    t = theta[2 * n_groups:]
    finite = jnp.isfinite(hi)
    spin = jnp.where(finite, lo + jnp.where(finite, hi - lo, 1.0) * jax.nn.sigmoid(t), lo + jnp.exp(t))
    return Kv, Kz0, spin


def _to_theta(Kv, Kz0, spin, lo, hi):
    """Inverse of `_to_natural` (clipped to |theta| <= THETA_MAX)."""
    lo, hi, spin = (np.asarray(a, float) for a in (lo, hi, spin))
    finite = np.isfinite(hi)
    frac = (spin - lo) / np.where(finite, hi - lo, 1.0)
    with np.errstate(divide="ignore"):
        t = np.where(finite, np.log(frac) - np.log1p(-frac), np.log(np.maximum(spin - lo, 1e-300)))
    return np.clip(np.concatenate([np.log(Kv), np.log(Kz0), t]), -THETA_MAX, THETA_MAX)


def natural_values(problem, theta):
    """Flat natural parameter values in `problem.names` order."""
    Kv, Kz0, spin = _to_natural(jnp.asarray(theta), len(problem.groups), problem.data.lo, problem.data.hi)
    return np.concatenate([np.asarray(Kv), np.asarray(Kz0), np.asarray(spin)])


def theta_of(problem, values):
    """theta for flat natural parameter values in `problem.names` order."""
    G = len(problem.groups)
    v = np.asarray(values, float)
    return _to_theta(v[:G], v[G:2 * G], v[2 * G:], problem.data.lo, problem.data.hi)


# ---- residuals --------------------------------------------------------------------

def _model(Kv, Kz0, spin, x, group, law, decay):
    """`penetration` (unchecked) of drops x with per-group Kv[G], Kz0[G] and the
    shared spin parameters spin[P] (the law's, then tau when the spin decays)."""
    kw = {p: spin[i] for i, p in enumerate(law.params)}
    if decay:
        kw["tau"] = spin[-1]
    return penetration(x["d"], x["rho"], x["rho_g"], x["phi"], x["h"], x["omega"], g=x["g"],
                       Kv=Kv[group], Kz0=Kz0[group], spin_law=law, check=False, **kw)


def _residuals_natural(Kv, Kz0, spin, data, law, decay):
    """Weighted residuals (N,), solver status (N,) and model depths [m] (N,)."""
    out = _model(Kv, Kz0, spin, data.x, data.group, law, decay)
    lp = jnp.log(out.depth)
    r = jnp.where(data.is_ratio, lp - lp[data.ref] - (data.log_meas - data.log_ref), lp - data.log_meas)
    return r * data.weight, out.status, out.depth


# ---- optimisation -----------------------------------------------------------------

@dataclass
class Fit:
    """Result of `fit_joint` / `fit_stepwise`.

    names, values, stderr: flat parameters (natural units: Kv, Kz0 dimensionless,
    spin parameters as their law defines them) and standard errors; cov, corr: their
    covariance and correlation matrices (Gauss-Newton, scaled by the residual
    variance). loss: sum of squared weighted residuals; residuals: (N,) weighted;
    predicted: (N,) model depth [m]. iterations: optax L-BFGS steps and
    Levenberg-Marquardt polish steps. grad_norm: |d loss / d theta| at the end.
    """

    method: str
    spin_law: str
    groups: list
    names: list
    values: np.ndarray
    stderr: np.ndarray
    cov: np.ndarray
    corr: np.ndarray
    loss: float
    n_points: int
    n_params: int
    converged: bool
    iterations: dict
    grad_norm: float
    reduced_chi2: float
    aic: float
    bic: float
    residuals: np.ndarray
    predicted: np.ndarray
    weighted: bool
    predicted_stderr: np.ndarray | None = None
    warnings: list = field(default_factory=list)
    excluded: list = field(default_factory=list)  # (file line, reason)
    extra: dict = field(default_factory=dict)

    def value(self, name):
        return float(self.values[self.names.index(name)])

    def to_json(self):
        """The fit.json layout of the README."""
        # stderr NaN (fixed or undetermined) is written as null by write_fit_json.
        pick = lambda n: {"value": self.value(n), "stderr": float(self.stderr[self.names.index(n)])}

        out = {
            "method": self.method,
            "spin_law": self.spin_law,
            "groups": {g: {"Kv": pick(f"Kv[{g}]"), "Kz0": pick(f"Kz0[{g}]")} for g in self.groups},
            "shared": {n: pick(n) for n in self.names[2 * len(self.groups):]},
            "loss": self.loss,
            "n_points": self.n_points,
            "converged": self.converged,
            "iterations": sum(self.iterations.values()),
            "iterations_by_stage": self.iterations,
            "grad_norm": self.grad_norm,
            "reduced_chi2": self.reduced_chi2,
            "aic": self.aic,
            "bic": self.bic,
            "parameters": self.names,
            "correlation": np.asarray(self.corr).tolist(),
            "covariance": np.asarray(self.cov).tolist(),
            "decay": "tau" in self.names,
            "warnings": self.warnings,
            "excluded": [{"line": int(l), "reason": r} for l, r in self.excluded],
        }
        return out


@partial(jax.jit, static_argnames=("law", "G", "decay"))
def _kernel(theta, data, rows, law, G, decay):
    """Weighted residuals r (N,), their Jacobian d r / d theta (N, P) by forward mode
    through the ODE solve, d log(depth) / d theta (N, P) for prediction errors, the
    model depths [m] (N,) and the solver status (N,).
    Every stage of a fit calls this one compiled function."""

    def res(t):
        Kv, Kz0, spin = _to_natural(t, G, data.lo, data.hi)
        r, status, depth = _residuals_natural(Kv, Kz0, spin, data, law, decay)
        logd = jnp.log(depth)
        r = r * jnp.sqrt(rows)  # rows: weights of the squared residuals (0 leaves a drop out)
        return (r, logd), (r, status, depth)  # aux: primal values, no second trace

    (J, J_logd), (r, status, depth) = jax.jacfwd(res, has_aux=True)(theta)
    return r, J, J_logd, depth, status


class _Evaluator:
    """Host-side view of `_kernel` for one (problem, rows, free) triple: loss,
    gradient and Jacobian restricted to the free parameters, cached per theta."""

    def __init__(self, problem, rows, free):
        self.args = (problem.data, jnp.asarray(rows, float))
        self.static = dict(law=problem.law, G=len(problem.groups), decay=problem.decay)
        self.free = np.asarray(free)
        self.calls = 0
        self._key = None

    def __call__(self, theta):
        key = np.asarray(theta).tobytes()
        if key != self._key:
            r, J, J_logd, depth, status = self._kernel(theta)
            self._key, self.r, self.J, self.J_logd, self.depth, self.status = key, r, J, J_logd, depth, status
        return self

    def _kernel(self, theta):
        self.calls += 1
        out = _kernel(jnp.asarray(theta), *self.args, **self.static)
        r, J, J_logd, depth, status = (np.asarray(a) for a in out)
        return r, J[:, self.free], J_logd[:, self.free], depth, status

    def loss(self, theta):
        r = self(theta).r
        return float(r @ r) if np.all(np.isfinite(r)) else math.inf

    def grad(self, theta):
        e = self(theta)
        return 2.0 * e.J.T @ e.r


_LBFGS = optax.scale_by_lbfgs()  # memory 10
_lbfgs_update = jax.jit(_LBFGS.update)  # module level: compiled once per process, not per fit


def _lbfgs(ev, theta0, *, max_iter=200, ftol=1e-10, progress=False):
    """optax's L-BFGS direction (scale_by_lbfgs, memory 10) with a backtracking
    Armijo line search on the host. The line search reuses the one compiled kernel
    instead of tracing the solver again inside optax's zoom search, which would
    triple the compile time. Stops when the loss falls by less than ftol
    (relative) in a step. Returns (theta, iterations)."""
    free = ev.free
    theta = np.array(theta0, float)
    x = jnp.asarray(theta[free])
    state = _LBFGS.init(x)
    update = _lbfgs_update
    f, last = ev.loss(theta), time.monotonic()
    it = 0
    for it in range(1, max_iter + 1):
        g = ev.grad(theta)
        direction, state = update(jnp.asarray(g), state, x)
        direction = -np.asarray(direction)
        slope = float(g @ direction)
        if slope >= 0:  # not a descent direction (stale curvature): steepest descent
            direction, slope = -g, -float(g @ g)
        step = 1.0
        while True:
            trial = theta.copy()
            trial[free] = np.clip(trial[free] + step * direction, -THETA_MAX, THETA_MAX)
            f_new = ev.loss(trial)
            if f_new <= f + 1e-4 * step * slope or step < 1e-12:
                break
            step *= 0.5
        theta, x = trial, jnp.asarray(trial[free])
        done = f - f_new <= ftol * max(f, 1e-300)
        f = f_new
        if progress and time.monotonic() - last > 1.0:
            print(f"  L-BFGS iteration {it}: loss {f:.6g}", flush=True)
            last = time.monotonic()
        if done:
            break
    return theta, it


def _levenberg_marquardt(ev, theta0, *, max_iter=100, xtol=1e-12):
    """Levenberg-Marquardt on the forward-mode Jacobian (Marquardt's diagonal
    scaling). Returns (theta, iterations, converged)."""
    free = ev.free
    theta = np.array(theta0, float)
    lam = 1e-3
    for it in range(1, max_iter + 1):
        e = ev(theta)
        r, J = e.r, e.J
        f = float(r @ r)
        A, g = J.T @ J, J.T @ r
        D = np.diag(np.maximum(np.diag(A), 1e-300))
        while True:
            delta = np.linalg.solve(A + lam * D, -g)
            trial = theta.copy()
            trial[free] = np.clip(trial[free] + delta, -THETA_MAX, THETA_MAX)
            if ev.loss(trial) < f or lam > 1e16:
                break
            lam *= 4.0
        small = np.linalg.norm(delta) <= xtol * (np.linalg.norm(theta[free]) + xtol)
        if ev.loss(trial) < f:
            theta, lam = trial, max(lam / 4.0, 1e-12)
        if small or lam > 1e16:
            return theta, it, True
    return theta, max_iter, False


def _minimize(problem, theta0, rows, free, *, lbfgs=True, progress=False):
    """Minimise sum r^2 over the free entries of theta: optax L-BFGS from theta0,
    then a Levenberg-Marquardt polish. Returns (theta, iterations by stage,
    |grad| at the end, converged, evaluator at the optimum)."""
    ev = _Evaluator(problem, rows, free)
    theta, n_lbfgs = _lbfgs(ev, theta0, progress=progress) if lbfgs else (np.asarray(theta0, float), 0)
    theta, n_lm, ok = _levenberg_marquardt(ev, theta)
    gnorm = float(np.linalg.norm(ev.grad(theta)))
    # Converged: LM's step fell below xtol and the gradient vanishes (relative to
    # the loss); a flat, undetermined direction fails the second test.
    ok = ok and gnorm <= 1e-6 * (1.0 + ev.loss(theta))
    its = {"lbfgs": n_lbfgs, "levenberg_marquardt": n_lm, "kernel_calls": ev.calls}
    return theta, its, gnorm, ok, ev(theta)


def _statistics(problem, ev, theta):
    """Covariance in natural parameters from the Jacobian at the optimum
    (Gauss-Newton, scaled by the residual variance) and the fit statistics."""
    e = ev(theta)
    free, G = ev.free, len(problem.groups)
    dnat = np.asarray(jax.jacfwd(lambda t: jnp.concatenate(_to_natural(t, G, problem.data.lo, problem.data.hi)))(
        jnp.asarray(theta)))
    dnat = np.diag(dnat)[free]  # the map theta -> natural is elementwise
    rows = np.asarray(ev.args[1]) > 0
    n, k = int(rows.sum()), int(free.sum())
    rss = float(e.r @ e.r)
    dof = max(n - k, 1)
    notes = []
    JTJ = e.J.T @ e.J
    cond = np.linalg.cond(JTJ) if k else 1.0
    if not np.isfinite(cond) or cond > 1e12:
        notes.append(f"the covariance is singular or ill-conditioned (cond(J^T J) = {cond:.2e}): "
                     "some parameters are not determined by these data and their standard errors are not reliable")
    cov_t = np.linalg.pinv(JTJ) * rss / dof
    cov = np.full((len(theta), len(theta)), np.nan)
    cov[np.ix_(free, free)] = dnat[:, None] * cov_t * dnat[None, :]
    se = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    stats = dict(loss=rss, n_points=n, n_params=k, reduced_chi2=rss / dof, residuals=e.r,
                 predicted_stderr=e.depth * _delta_method(e.J_logd, cov_t))
    stats.update(_information(rss, n, k, problem.ds.columns["sigma"] is not None))
    return cov, se, corr, stats, notes


def _delta_method(jac, cov):
    """Standard error of each output from its parameter gradient (rows of jac) and
    the parameter covariance: sqrt(g_i C g_i^T)."""
    return np.sqrt(np.maximum(np.einsum("ip,pq,iq->i", jac, cov, jac), 0.0))


def _information(loss, n, k, weighted):
    """AIC and BIC from the Gaussian log-likelihood (up to a constant): with sigma
    given, -2 log L = chi^2; without, sigma is estimated and -2 log L = n log(RSS/n)."""
    m2ll = loss if weighted else n * math.log(max(loss, 1e-300) / n)
    return {"aic": m2ll + 2 * k, "bic": m2ll + k * math.log(n)}


def _bound_notes(problem, theta, free):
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


def default_start(problem):
    """Generic starting values, far from typical answers: Kv = 1, Kz0 = 10 in every
    group, spin parameters in the middle of their range (or 0.1 on a half line)."""
    G = len(problem.groups)
    lo, hi = np.asarray(problem.data.lo), np.asarray(problem.data.hi)
    mid = np.where(np.isfinite(hi), 0.5 * (lo + np.where(np.isfinite(hi), hi, 0.0)), lo + 0.1)
    return np.ones(G), np.full(G, 10.0), mid


def _theta_start(problem, start, fixed):
    Kv0, Kz00, spin0 = (np.array(a, float) for a in (start if start is not None else default_start(problem)))
    G = len(problem.groups)
    values = np.concatenate([Kv0, Kz00, spin0])
    free = np.ones(values.shape, bool)
    for name, v in (fixed or {}).items():
        if name not in problem.names:
            raise ValueError(f"cannot fix {name!r}: the parameters are {problem.names}")
        j = problem.names.index(name)
        values[j], free[j] = float(v), False
    if not problem.spin_free:
        free[2 * G:] = False
    theta0 = theta_of(problem, values)
    if not np.all(np.isfinite(theta0)):
        raise ValueError(f"starting or fixed values outside the allowed ranges: {dict(zip(problem.names, values))}")
    return theta0, free


def fit_joint(problem, start=None, *, fixed=None, rows=None, lbfgs=True, progress=False):
    """Fit every free parameter to every residual at once (see module docstring).

    start: optional (Kv[G], Kz0[G], spin[P]) natural starting values (default
    `default_start`). fixed: {parameter name: value} held constant, e.g.
    {"Kv[dem]": 0.68}. rows: optional weights (N,) of the squared residuals, e.g.
    0/1 for cross-validation or counts for a bootstrap resample. lbfgs=False skips
    the optax phase (for a warm start next to the optimum). Returns a `Fit`.
    """
    theta0, free = _theta_start(problem, start, fixed)
    rows = np.ones(problem.ds.n) if rows is None else np.asarray(rows, float)
    theta, its, gnorm, ok, ev = _minimize(problem, theta0, rows, free, lbfgs=lbfgs, progress=progress)
    cov, se, corr, stats, notes = _statistics(problem, ev, theta)
    if fixed:
        notes.insert(0, "fixed (not fitted): " + ", ".join(f"{k} = {v:g}" for k, v in fixed.items()))
    return Fit(method="joint", spin_law=problem.law.name, groups=problem.groups, names=problem.names,
               values=natural_values(problem, theta), stderr=se, cov=cov, corr=corr, converged=ok,
               iterations=its, grad_norm=gnorm, predicted=ev.depth,
               weighted=problem.ds.columns["sigma"] is not None,
               warnings=notes + _bound_notes(problem, theta, free), **stats)


@jax.jit
def _chi_for_depth(target, Kv, Kz0, x):
    """chi such that the ODE depth with Kz = Kz0 (1 - chi) equals target [m] (N,),
    by bisection on log(Kz / Kz0) in [-14, 7] (depth falls monotonically with Kz).
    Also returns whether the root lies inside the bracket."""

    def depth(logk):
        return penetration(x["d"], x["rho"], x["rho_g"], x["phi"], x["h"], 0.0, g=x["g"], Kv=Kv,
                           Kz0=Kz0 * jnp.exp(logk), C=0.0, check=False).depth

    def body(_, b):
        lo, hi = b
        mid = 0.5 * (lo + hi)
        deeper = depth(mid) > target
        return jnp.where(deeper, mid, lo), jnp.where(deeper, hi, mid)

    lo, hi = jax.lax.fori_loop(0, 60, body, (jnp.full_like(target, -14.0), jnp.full_like(target, 7.0)))
    logk = 0.5 * (lo + hi)
    return 1.0 - jnp.exp(logk), (logk > -13.9) & (logk < 6.9)


def fit_stepwise(problem, *, fixed=None, progress=False):
    """The paper's procedure, for the linear law: (1) Kv, Kz0 per group on the
    omega = 0 drops; (2) chi for each spinning drop by a root solve of the ODE
    depth; (3) C by least squares of chi = C nu through the origin. The result is
    evaluated on the joint objective, so its loss compares with `fit_joint`'s."""
    if problem.law.name != "linear":
        raise ValueError("the stepwise procedure is the paper's, for the linear spin law only")
    G, n = len(problem.groups), problem.ds.n
    c = problem.ds.columns
    still = c["omega"] == 0
    theta0, free = _theta_start(problem, None, fixed)
    free[2 * G:] = False
    theta, its, gnorm, ok, ev1 = _minimize(problem, theta0, still.astype(float), free, progress=progress)
    _, se1, _, _, _ = _statistics(problem, ev1, theta)
    values = natural_values(problem, theta)
    Kv, Kz0 = values[:G], values[G:2 * G]

    # Step 2. Target: the measured ratio times the model's reference depth where a
    # ratio exists (as in the objective), else the measured depth.
    spin = ~still
    gidx = np.asarray(problem.data.group)
    depth0 = ev1.depth[np.asarray(problem.data.ref)]
    ratio = np.asarray(problem.data.is_ratio)
    target = np.where(ratio, depth0 * np.exp(np.asarray(problem.data.log_meas - problem.data.log_ref)), c["delta"])
    x = problem.data.x
    chi, inside = (np.asarray(a) for a in _chi_for_depth(jnp.asarray(target), jnp.asarray(Kv[gidx]),
                                                         jnp.asarray(Kz0[gidx]), x))
    use = spin & inside
    excluded = [(int(problem.ds.lines[i]), "stepwise step 2: no chi in range reproduces this depth")
                for i in np.where(spin & ~inside)[0]]
    # Step 3.
    nu = problem.nu
    C = float(np.sum(chi[use] * nu[use]) / np.sum(nu[use] ** 2)) if use.any() else 0.0
    dof = max(int(use.sum()) - 1, 1)
    se_C = math.sqrt(np.sum((chi[use] - C * nu[use]) ** 2) / dof / np.sum(nu[use] ** 2)) if use.any() else math.nan
    values = np.concatenate([Kv, Kz0, [C]])
    se = np.concatenate([se1[:2 * G], [se_C]])

    notes = []
    k = int(free.sum()) + 1
    hi = float(problem.data.hi[0])
    if C < hi:
        ev = _Evaluator(problem, np.ones(n), np.ones(len(values), bool))
        e = ev(theta_of(problem, values))
        r, loss, predicted = e.r, float(e.r @ e.r), e.depth
    else:
        r = predicted = np.full(n, np.nan)
        loss = math.inf
        notes.append(f"the stepwise C = {C:.4g} gives C nu >= 1 (no stopping point) for the largest nu = "
                     f"{1 / hi:.4g}: its joint loss is infinite")
    cov = np.diag(se**2)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    return Fit(method="stepwise", spin_law="linear", groups=problem.groups, names=problem.names, values=values,
               stderr=se, cov=cov, corr=corr, loss=loss, n_points=n, n_params=k, converged=ok, iterations=its,
               grad_norm=gnorm, reduced_chi2=loss / max(n - k, 1), residuals=r, predicted=predicted,
               weighted=c["sigma"] is not None, warnings=notes, excluded=excluded,
               extra={"nu": nu[use], "chi": chi[use], "chi_group": gidx[use]},
               **_information(loss, n, k, c["sigma"] is not None))


@partial(jax.jit, static_argnames=("law", "decay", "G"))
def _depth_and_jacobian(values, x, gidx, law, decay, G):
    def depth(v):
        out = _model(v[:G], v[G:2 * G], v[2 * G:], x, gidx, law, decay)
        return out.depth, (out.depth, out.status)

    J, (d, status) = jax.jacfwd(depth, has_aux=True)(values)
    return d, J, status


def predict_with_stderr(params, columns, labels):
    """Model depths [m] and their delta-method standard errors [m] for new drops.

    params: a fit.json dict (`Fit.to_json()`); columns: dict of arrays d, rho, rho_g,
    phi, h, omega, g (SI); labels: group of each drop (names in params["groups"]).
    Returns (depth, stderr, status) arrays; status as `jaxpen.penetration`.
    """
    law = get_spin_law(params["spin_law"])
    groups = list(params["groups"])
    names = params["parameters"]
    G = len(groups)
    pick = {f"{k}[{g}]": v["value"] for g, p in params["groups"].items() for k, v in p.items()}
    pick.update({k: v["value"] for k, v in params["shared"].items()})
    values = jnp.asarray([pick[n] for n in names], float)
    cov = np.nan_to_num(np.array(params["covariance"], dtype=float))  # fixed parameters: no variance
    gidx = jnp.asarray([groups.index(g) for g in labels])
    x = {k: jnp.asarray(columns[k], float) for k in ("d", "rho", "rho_g", "phi", "h", "omega", "g")}
    depth, J, status = (np.asarray(a) for a in
                        _depth_and_jacobian(values, x, gidx, law, bool(params.get("decay", False)), G))
    return depth, _delta_method(J, cov), status


# ---- bootstrap -------------------------------------------------------------------

class Resamples(NamedTuple):
    """B resampled data sets, as arrays (B, N): weights of the squared residuals,
    log measured depths and log measured references."""

    weights: np.ndarray
    log_meas: np.ndarray
    log_ref: np.ndarray


def resample(problem, fit, B, *, seed=0, scheme="parametric"):
    """B resampled data sets (seeded).

    "parametric" (default): new measurements drawn from the fitted model with the
    stated errors, log delta* = log delta_model + e, e ~ N(0, sigma / delta) (with
    no sigma column, the residual standard deviation); the references delta0 are
    recomputed from the new omega = 0 drops, so the error a shared reference passes
    to all its ratios is resampled too. "bayesian": Rubin's Bayesian bootstrap,
    n x Dirichlet(1, ..., 1) weights on the measured drops (no drop ever leaves the
    fit). "cases": classical case resampling, counts of n draws with replacement.
    The two weighting schemes keep each reference's error fixed, so they
    understate the error of parameters set by a few shared references.
    """
    rng = np.random.default_rng(seed)
    n = problem.ds.n
    ones = np.ones((B, n))
    log_meas = np.broadcast_to(np.asarray(problem.data.log_meas), (B, n))
    log_ref = np.broadcast_to(np.asarray(problem.data.log_ref), (B, n))
    if scheme == "parametric":
        scale = 1.0 if fit.weighted else math.sqrt(fit.loss / max(fit.n_points - fit.n_params, 1))
        new = np.log(fit.predicted) + scale * problem.rel * rng.standard_normal((B, n))
        return Resamples(ones, new, new @ problem.ref_matrix.T)
    if scheme == "bayesian":
        return Resamples(n * rng.dirichlet(np.ones(n), size=B), log_meas, log_ref)
    if scheme == "cases":
        return Resamples(rng.multinomial(n, np.full(n, 1.0 / n), size=B).astype(float), log_meas, log_ref)
    raise ValueError(f"bootstrap scheme must be 'parametric', 'bayesian' or 'cases', got {scheme!r}")


def _refit(theta0, free, data, sample, law, G, decay, n_iter):
    """Levenberg-Marquardt from theta0 (the full-data optimum) on one resampled
    data set `sample` (weights, log_meas, log_ref), with a fixed number of steps
    so that B resamples run as one vmapped computation. Each step costs one kernel
    call: the trial point's residuals and Jacobian are kept if the loss falls.
    Steps are capped at 1 in theta (log parameters), and a parameter a resample
    leaves undetermined gets the absolute damping only. Returns (theta, |grad|)."""
    weights, log_meas, log_ref = sample
    data = data._replace(log_meas=log_meas, log_ref=log_ref)
    fixed = (~free).astype(theta0.dtype)

    def evaluate(theta):
        r, J, _, _, _ = _kernel(theta, data, weights, law, G, decay)
        return r, J * free, jnp.sum(r**2)

    def step(carry, _):
        theta, r, J, f, lam = carry
        A = J.T @ J
        damp = lam * (jnp.diag(jnp.diag(A)) + 1e-12 * jnp.trace(A) * jnp.eye(A.shape[0]))
        delta = jnp.linalg.solve(A + damp + jnp.diag(fixed), -J.T @ r) * free
        delta = delta / jnp.maximum(1.0, jnp.linalg.norm(delta))
        trial = theta + delta
        r_t, J_t, f_t = evaluate(trial)
        better = jnp.isfinite(f_t) & (f_t < f)
        keep = lambda new, old: jnp.where(better, new, old)
        return (keep(trial, theta), keep(r_t, r), keep(J_t, J), keep(f_t, f),
                jnp.where(better, lam / 4.0, lam * 4.0)), None

    r, J, f = evaluate(theta0)
    (theta, r, J, f, _), _ = jax.lax.scan(step, (theta0, r, J, f, jnp.asarray(1e-3)), None, length=n_iter)
    return theta, jnp.linalg.norm(2.0 * J.T @ r)


_refit_one = jax.jit(_refit, static_argnames=("law", "G", "decay", "n_iter"))


@partial(jax.jit, static_argnames=("law", "G", "decay", "n_iter"))
def _refit_many(theta0, free, data, samples, law, G, decay, n_iter):
    # vmapped in groups of resamples of about CHUNK drops in all: larger vmapped
    # solver batches run slower per drop on a CPU (measured, see benchmarks/).
    per = max(1, CHUNK // data.group.shape[0])
    return jax.lax.map(lambda s: _refit(theta0, free, data, s, law, G, decay, n_iter), samples, batch_size=per)


def bootstrap(problem, fit, samples, *, fixed=None, n_iter=10, vmapped=True):
    """Refit the `Resamples` `samples` starting from `fit`, as one vmapped
    computation (or, with vmapped=False, a Python loop of the same refit, for
    comparison). Returns {"values": (B, P) natural parameters, "grad_norm": (B,),
    "converged": (B,) bool, "low", "high": 2.5 and 97.5 percentiles (P,)}."""
    G = len(problem.groups)
    theta_hat = theta_of(problem, fit.values)
    _, free = _theta_start(problem, None, fixed)
    args = (jnp.asarray(theta_hat), jnp.asarray(free), problem.data)
    static = dict(law=problem.law, G=G, decay=problem.decay, n_iter=n_iter)
    samples = tuple(jnp.asarray(a) for a in samples)
    if vmapped:
        thetas, gnorm = _refit_many(*args, samples, **static)
    else:
        out = [_refit_one(*args, tuple(a[b] for a in samples), **static) for b in range(samples[0].shape[0])]
        thetas, gnorm = jnp.stack([o[0] for o in out]), jnp.stack([o[1] for o in out])
    values = np.stack([natural_values(problem, t) for t in np.asarray(thetas)])
    gnorm = np.asarray(gnorm)
    # |grad| ~ 1e-5 (1 + loss) is the floor the ODE tolerance leaves in a refit.
    ok = np.isfinite(gnorm) & (gnorm <= 1e-5 * (1.0 + fit.loss)) & np.all(np.isfinite(values), axis=1)
    low, high = (np.percentile(values[ok], q, axis=0) if ok.any() else np.full(values.shape[1], np.nan)
                 for q in (2.5, 97.5))
    return {"values": values, "grad_norm": gnorm, "converged": ok, "low": low, "high": high}
