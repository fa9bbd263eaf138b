"""Published depth laws as baselines for `compare`: closed forms in the drop height,
fitted to the same log depths with the same weights as the ODE's spin laws, so that
their AIC and cross-validated error stand beside the ODE's.

- "power law (paper)": the paper's scaling, delta~0 = A H~0^alpha with the total
  distance H~0 = h~ + delta~0 (tilde: over the length L, its Fig. 3; its own fit is
  A = 0.49, alpha = 0.4), times 1 + B nu for a spinning drop (its Fig. 4, B = 0.08):
  A, alpha and B shared by every bed, 3 parameters. In SI units delta0 = K (h + delta0)^alpha
  with K = A L^(1 - alpha).
- "Uehara et al. 2003": delta = (0.14 / mu) (rho / rho_b)^(1/2) d^(2/3) H^(1/3), with
  H = h + delta and the bed's bulk density rho_b = rho_g phi (Phys. Rev. Lett. 90,
  194301), mu the one parameter (about the tangent of the angle of repose); it has no
  spin.

A depth solves x = ln K + alpha ln(h + e^x), x = ln delta0: the difference
f(x) = x - ln K - alpha ln(h + e^x) rises (f' >= 1 - alpha > 0) and is concave, so
Newton's iteration from below the root climbs to it, quadratically at the end. Each law
predicts from the drop's conditions alone (h, not the measured H = h + delta that a
plot of the literature puts on its axis), as the ODE does, so the likelihoods compare.
The fit is the package's Levenberg-Marquardt on the weighted log residuals, with the
Jacobian by forward differentiation through the iteration.
"""

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from .._inference.levenberg_marquardt import levenberg_marquardt
from .._inference.stats import information
from .._physics.scaling import length_scale

NEWTON = 40  # iterations: from the start below, the root to rounding in well under 20


def _log_depth(log_K, alpha, h):
    """ln delta of delta = K (h + delta)^alpha (alpha < 1), elementwise."""
    x = jnp.zeros_like(h) + log_K / (1.0 - alpha)  # the root for h = 0: below every root with h > 0

    def newton(_, x):
        e = jnp.exp(x)
        f = x - log_K - alpha * jnp.log(h + e)
        return x - f / (1.0 - alpha * e / (h + e))

    return jax.lax.fori_loop(0, NEWTON, newton, x)


def _power_law(p, c):
    log_A, alpha, B = p
    log_L = jnp.log(length_scale(c["d"], c["rho"], c["rho_g"], c["phi"]))
    return _log_depth(log_A + (1.0 - alpha) * log_L, alpha, c["h"]) + jnp.log1p(B * c["nu"])


def _uehara(p, c):
    (log_mu,) = p
    log_K = math.log(0.14) - log_mu + 0.5 * jnp.log(c["rho"] / (c["rho_g"] * c["phi"])) + 2.0 / 3.0 * jnp.log(c["d"])
    return _log_depth(log_K, 1.0 / 3.0, c["h"])


# name: (model of ln delta, parameter names (the fitted scale), start, natural values)
LAWS = {
    "power law (paper)": (_power_law, ("ln A", "alpha", "B"), (math.log(0.49), 0.4, 0.08),
                          lambda p: {"A": math.exp(p[0]), "alpha": p[1], "B": p[2]}),
    "Uehara et al. 2003": (_uehara, ("ln mu",), (math.log(0.6),), lambda p: {"mu": math.exp(p[0])}),
}


@partial(jax.jit, static_argnames="name")
def _residuals_and_jacobian(p, c, log_meas, rel, rows, name):
    model = LAWS[name][0]
    r = lambda q: rows * (model(q, c) - log_meas) / rel
    return r(p), jax.jacfwd(r)(p)


class _Evaluator:
    """The fit's residuals r (N,) and Jacobian J (N, P) at p, as
    `levenberg_marquardt` reads an evaluator."""

    def __init__(self, name, problem, rows):
        c = problem.ds.columns
        drops = {k: jnp.asarray(c[k]) for k in ("d", "rho", "rho_g", "phi", "h")} | {"nu": jnp.asarray(problem.nu)}
        self.args = (drops, jnp.log(jnp.asarray(c["delta"])), jnp.asarray(problem.rel), jnp.asarray(rows))
        self.name = name
        self.free = np.ones(len(LAWS[name][1]), bool)

    def __call__(self, p):
        r, J = (np.asarray(a) for a in _residuals_and_jacobian(jnp.asarray(p), *self.args, name=self.name))
        return _Residuals(r, J)

    def grad(self, p):
        e = self(p)
        return 2.0 * e.J.T @ e.r


class _Residuals:
    def __init__(self, r, J):
        self.r, self.J = r, J


def fit_law(name, problem, rows=None):
    """(parameters on the fitted scale (P,), converged) of one law fitted to the
    problem's drops (rows: weights 0 or 1 of each drop, default all)."""
    rows = np.ones(problem.ds.n) if rows is None else rows
    p, _, ok = levenberg_marquardt(_Evaluator(name, problem, rows), np.asarray(LAWS[name][2], float))
    return p, ok


def baseline_rows(problem, folds, fold, best_aic):
    """A row of `compare`'s table for each law of LAWS: k, loss, reduced chi^2, AIC,
    dAIC (to `best_aic`, the ODE's lowest), BIC, the cross-validated RMS residual over
    the folds `fold` (N,) (-1: always in training), converged and the parameters."""
    n = problem.ds.n
    out = []
    for name, (_, _, _, natural) in LAWS.items():
        every = _Evaluator(name, problem, np.ones(n))  # the residuals of every drop
        p, ok = fit_law(name, problem)
        r = every(p).r
        loss, k = float(r @ r), len(p)
        held = np.empty(n)
        for f in range(folds):
            q, _ = fit_law(name, problem, (fold != f).astype(float))
            held[fold == f] = every(q).r[fold == f]
        info = information(loss, n, k, problem.weighted)
        out.append({"model": name, "k": k, "loss": loss, "reduced_chi2": loss / (n - k), **info,
                    "delta_aic": info["aic"] - best_aic, "cv_rmse": math.sqrt(np.mean(held[fold >= 0] ** 2)),
                    "converged": ok, "parameters": natural(p), "warnings": []})
    return out
