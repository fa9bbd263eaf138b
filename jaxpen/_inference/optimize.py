"""The optimiser: optax L-BFGS from generic starting values, then a
Levenberg-Marquardt polish (`levenberg_marquardt`), both on the one compiled
forward-mode kernel."""

import time
from functools import cache

import jax
import numpy as np

from .._runtime import cache as _cache
from .levenberg_marquardt import GRAD_TOL, levenberg_marquardt
from .objective import Evaluator
from .params import THETA_MAX


@cache  # once per process: compiled once per size, not per fit (eager, init alone
def _lbfgs_transform():  # compiled 7 small programs); optax loads when first fitting
    import optax

    lbfgs = optax.scale_by_lbfgs()  # memory 10
    return lbfgs, jax.jit(lbfgs.init), jax.jit(lbfgs.update)


def _kept(name, fn, args, out):
    """fn(*args) through the export cache; out: a pytree of fn's output structure."""
    return _cache.call(name, fn, {}, args, lambda leaves: jax.tree.unflatten(jax.tree.structure(out), leaves))


def _lbfgs(ev, theta0, *, max_iter=200, ftol=1e-10, progress=False):
    """optax's L-BFGS direction (scale_by_lbfgs, memory 10) with a backtracking
    Armijo line search on the host. The line search reuses the one compiled kernel
    instead of tracing the solver again inside optax's zoom search, which would
    triple the compile time. Stops when the loss falls by less than ftol
    (relative) in a step, or when no step lowers it: where the line search finds
    no lower loss along the L-BFGS direction, steepest descent is tried once, and
    where that fails too the last point is kept (a point of higher or infinite loss
    never is). Returns (theta, iterations)."""
    free = ev.free
    theta = np.array(theta0, float)
    x = jax.device_put(theta[free])
    lbfgs, init, update = _lbfgs_transform()
    # through the export cache, so that a warm command neither traces nor lowers them
    state = _kept("lbfgs init", init, (x,), jax.eval_shape(lbfgs.init, x))
    f, last = ev.loss(theta), time.monotonic()
    it = 0
    for it in range(1, max_iter + 1):
        g = ev.grad(theta)
        direction, state = _kept("lbfgs update", update, (jax.device_put(g), state, x), (x, state))
        direction = -np.asarray(direction)
        found = None
        if float(g @ direction) < 0:  # else not a descent direction (stale curvature)
            found = _line_search(ev, theta, f, direction, float(g @ direction))
        if found is None:  # steepest descent
            found = _line_search(ev, theta, f, -g, -float(g @ g))
        if found is None:  # no step lowers the loss: theta is kept
            break
        theta, f_new = found
        x = jax.device_put(theta[free])
        done = f - f_new <= ftol * max(f, 1e-300)
        f = f_new
        if progress and time.monotonic() - last > 1.0:
            print(f"  L-BFGS iteration {it}: loss {f:.6g}", flush=True)
            last = time.monotonic()
        if done:
            break
    return theta, it


def _line_search(ev, theta, f, direction, slope):
    """Backtracking from a full step along `direction` (slope: the loss's
    derivative along it, < 0): (trial theta, its loss) at the first Armijo point,
    or at a step below 1e-12 whose loss is below f; None where none is."""
    step = 1.0
    while True:
        trial = theta.copy()
        trial[ev.free] = np.clip(trial[ev.free] + step * direction, -THETA_MAX, THETA_MAX)
        f_new = ev.loss(trial)
        if f_new <= f + 1e-4 * step * slope:
            return trial, f_new
        if step < 1e-12:
            return (trial, f_new) if f_new < f else None
        step *= 0.5


SEARCHES = ("auto", "exact", "ode")


def minimize(problem, theta0, rows, free, *, lbfgs=True, search="auto", progress=False):
    """Minimise sum r^2 over the free entries of theta: optax L-BFGS from theta0,
    then a Levenberg-Marquardt polish on the ODE. Returns (theta, iterations by
    stage, |grad| at the end, converged, evaluator at the optimum).

    search: the model L-BFGS searches on. "exact" (what "auto" means with constant
    spin): the closed form, the ODE's model to ~1e-11 in a kernel 10x cheaper to
    run but one more to compile; the polish and every statistic are the ODE's
    (but at a costly theta: `objective.Evaluator`).
    "ode" (what "auto" means with spin decay): the ODE kernel, which pays in a
    process that fits once."""
    if search not in SEARCHES:
        raise ValueError(f"search must be one of {SEARCHES}, got {search!r}")
    if search == "exact" and problem.layout.decay:
        raise ValueError("search='exact' has no closed form with spin decay; use 'auto' or 'ode'")
    ev = Evaluator(problem, rows, free)
    closed_form = lbfgs and search != "ode" and not problem.layout.decay
    search = Evaluator(problem, rows, free, method="exact") if closed_form else ev
    theta, n_lbfgs = _lbfgs(search, theta0, progress=progress) if lbfgs else (np.asarray(theta0, float), 0)
    # Converged: LM stopped (a step below xtol, or flat steps) and the gradient
    # vanishes (relative to the loss); a flat, undetermined direction fails the
    # second test. LM can also stop on flat steps while its damping is large (after
    # rejected trials), short of the minimum: one restart with fresh damping then
    # finishes in a few steps (measured on compare's decay and rational fits, whose
    # flag flipped with the last bits of the kernel's rounding).
    n_lm = 0
    for _ in range(2):
        theta, n, ok = levenberg_marquardt(ev, theta)
        n_lm += n
        gnorm = float(np.linalg.norm(ev.grad(theta)))
        ok = ok and gnorm <= GRAD_TOL * (1.0 + ev.loss(theta))
        if ok:
            break
    its = {"lbfgs": n_lbfgs, "levenberg_marquardt": n_lm, "kernel_calls": ev.calls,
           "closed_form_calls": 0 if search is ev else search.calls}
    return theta, its, gnorm, ok, ev(theta)
