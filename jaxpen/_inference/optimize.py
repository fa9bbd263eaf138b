"""The optimiser: optax L-BFGS from generic starting values, then a
Levenberg-Marquardt polish, both on the one compiled forward-mode kernel."""

import time
from functools import cache

import jax
import numpy as np

from .._runtime import cache as _cache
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


_ROUNDING = 1e-14  # relative rounding of a loss summed over ~100 drops, with margin
GRAD_TOL = 1e-6  # converged: |grad loss| <= GRAD_TOL (1 + loss)


def lm_solve(A, g, lam, floor=1e-300, xp=np):
    """The Levenberg-Marquardt step for the Gauss-Newton matrix A = J^T J and
    g = J^T r (half the gradient), with Marquardt's diagonal scaling: diag(A),
    at least `floor` (a column the data leave at 0). numpy or jax (xp)."""
    D = xp.diag(xp.maximum(xp.diag(A), floor))
    return xp.linalg.solve(A + lam * D, -g)


def lm_predicted(A, g, delta):
    """(linear part, whole) of the decrease of the loss that the Gauss-Newton
    model predicts for the step delta: -(2 g . delta + delta A delta)."""
    linear = -2.0 * (g @ delta)
    return linear, linear - delta @ A @ delta


def lm_damping(lam, growth, accepted, gain_ratio, xp=np):
    """Nielsen's update of the damping lam and its growth factor: after an
    accepted step, from the gain ratio (actual / predicted decrease of the loss):
    at most /4, for a good model (a poor one keeps or raises lam); after a
    rejected one, lam * growth, and growth doubled. Lowering lam by a fixed factor
    at every accepted step overshoots: the next trial is rejected, two kernel
    calls a step in compare's decay fits.
    """
    down = xp.maximum(lam * xp.maximum(0.25, 1.0 - (2.0 * gain_ratio - 1.0) ** 3), 1e-12)
    return xp.where(accepted, down, lam * growth), xp.where(accepted, 2.0, 2.0 * growth)


def _levenberg_marquardt(ev, theta0, *, max_iter=100, xtol=1e-12, ftol=1e-12):
    """Levenberg-Marquardt on the forward-mode Jacobian (Marquardt's diagonal
    scaling). Stops when a step is below xtol (relative to theta), or when two
    accepted steps in a row lower the loss by less than ftol (relative): a
    parameter running to the edge of its range (tau -> 0 is theta -> -inf) takes
    full-size steps that no longer change the loss. Where no step can lower the
    loss by more than its rounding, a step is taken if it lowers the norm of the
    gradient, and LM stops when it does not. That stop, and a damping above 1e16
    (no step lowers the loss), count as converged only where the gradient passes
    the test of `minimize` (|grad loss| <= GRAD_TOL (1 + loss), over the
    parameters not held at |theta| = THETA_MAX): else LM is stuck, not converged.
    Returns (theta, iterations, converged)."""
    free = ev.free
    theta = np.array(theta0, float)
    lam, growth = 1e-3, 2.0
    flat = 0
    for it in range(1, max_iter + 1):
        e = ev(theta)
        r, J = e.r, e.J
        f = float(r @ r)
        # A parameter clipped at |theta| = THETA_MAX whose descent direction points
        # further out is held for the step (an active bound): its column is ~0
        # there (tau = e^-40), and solving for it as well made the other steps
        # overshoot, one rejected trial in two and no convergence in 100 steps.
        t, grad = theta[free], J.T @ r
        act = ~(((t <= -THETA_MAX) & (grad > 0)) | ((t >= THETA_MAX) & (grad < 0)))
        A, g = J[:, act].T @ J[:, act], grad[act]
        while True:
            delta = np.zeros(t.size)
            delta[act] = lm_solve(A, g, lam)
            trial = theta.copy()
            trial[free] = np.clip(trial[free] + delta, -THETA_MAX, THETA_MAX)
            # Below the loss's rounding the loss cannot judge a step (the damping
            # then rose in vain, a kernel call each time): there the gradient
            # judges it (the kernel returns both).
            linear, predicted = (float(v) for v in lm_predicted(A, g, delta[act]))
            unresolved = linear <= _ROUNDING * f
            f_new = ev.loss(trial)
            if f_new < f or lam > 1e16 or unresolved:
                break
            lam, growth = (float(v) for v in lm_damping(lam, growth, False, 1.0))
        small = np.linalg.norm(delta) <= xtol * (np.linalg.norm(theta[free]) + xtol)
        gnorm = 2.0 * np.linalg.norm(g)  # |grad loss| at theta (g = J^T r is half of it)
        if f_new < f or (unresolved and np.linalg.norm(ev.grad(trial)[act]) < gnorm):
            gain_ratio = (f - f_new) / predicted if predicted > 0 else 1.0
            theta = trial
            lam, growth = (float(v) for v in lm_damping(lam, growth, True, gain_ratio))
            flat = flat + 1 if f - f_new <= ftol * f else 0
        elif unresolved or lam > 1e16:  # neither the loss nor the gradient falls: the optimum, to rounding, or stuck
            return theta, it, bool(gnorm <= GRAD_TOL * (1.0 + f))
        if lam > 1e16:  # a step taken at a damping that large is no sign of convergence
            return theta, it, bool(np.linalg.norm(ev.grad(theta)[act]) <= GRAD_TOL * (1.0 + f_new))
        if small or flat >= 2:
            return theta, it, True
    return theta, max_iter, False


SEARCHES = ("auto", "exact", "ode")


def minimize(problem, theta0, rows, free, *, lbfgs=True, search="auto", progress=False):
    """Minimise sum r^2 over the free entries of theta: optax L-BFGS from theta0,
    then a Levenberg-Marquardt polish on the ODE. Returns (theta, iterations by
    stage, |grad| at the end, converged, evaluator at the optimum).

    search: the model L-BFGS searches on. "exact" (what "auto" means with constant
    spin): the closed form, the ODE's model to ~1e-11 in a kernel 10x cheaper to
    run but one more to compile; the polish and every statistic are the ODE's.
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
        theta, n, ok = _levenberg_marquardt(ev, theta)
        n_lm += n
        gnorm = float(np.linalg.norm(ev.grad(theta)))
        ok = ok and gnorm <= GRAD_TOL * (1.0 + ev.loss(theta))
        if ok:
            break
    its = {"lbfgs": n_lbfgs, "levenberg_marquardt": n_lm, "kernel_calls": ev.calls,
           "closed_form_calls": 0 if search is ev else search.calls}
    return theta, its, gnorm, ok, ev(theta)
