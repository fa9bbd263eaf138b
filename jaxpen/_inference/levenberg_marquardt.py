"""Levenberg-Marquardt: one step, written once for numpy and for jax, that the
fit's polish and the profile's refits drive from the host (`levenberg_marquardt`,
with its stopping tests) and the bootstrap drives as a fixed number of steps under
`jax.lax.scan`, vmapped over resamples (`jaxpen._fit.bootstrap`).

A step: Marquardt's diagonally scaled Gauss-Newton step from J^T J and J^T r,
damped by Nielsen's update, over the parameters not held at a bound; one trial
point, kept where its loss is lower, or, where the step cannot lower the loss by
more than the loss's rounding, where it lowers the norm of the gradient.
"""

from typing import NamedTuple

import numpy as np

from .params import THETA_MAX

ROUNDING = 1e-14  # relative rounding of a loss summed over ~100 drops, with margin
GRAD_TOL = 1e-6  # converged: |grad loss| <= GRAD_TOL (1 + loss)
LAM_MAX = 1e16  # a damping above this: no step lowers the loss


def branch(xp):
    """where(condition, a, b) for a scalar condition: xp.where, traced; on the host
    (numpy) Python's branch, the same value at no array call's cost."""
    return xp.where if xp is not np else lambda c, a, b: a if c else b


def solve(A, g, lam, floor=0.0, xp=np):
    """The Levenberg-Marquardt step for the Gauss-Newton matrix A = J^T J and
    g = J^T r (half the gradient), with Marquardt's diagonal scaling.

    Args:
        A: (P, P) J^T J.
        g: (P,) J^T r.
        lam: the damping.
        floor: the least scale of a column, relative to the trace of A (a column
            the data leave at 0), and at least 1e-300.
        xp: numpy or jax.numpy.

    Returns:
        (P,) the step, solving (A + lam diag(max(diag A, floor))) delta = -g.
    """
    least = xp.maximum(floor * xp.trace(A), 1e-300) if floor else 1e-300
    return xp.linalg.solve(A + lam * xp.diag(xp.maximum(xp.diag(A), least)), -g)


def predicted(A, g, delta):
    """(linear part, whole) of the decrease of the loss that the Gauss-Newton
    model predicts for the step delta: -(2 g . delta + delta A delta).

    Args:
        A: (P, P) J^T J.
        g: (P,) J^T r.
        delta: (P,) the step.

    Returns:
        (linear part, whole), scalars.
    """
    linear = -2.0 * (g @ delta)
    return linear, linear - delta @ A @ delta


def damping(lam, growth, accepted, gain_ratio, xp=np):
    """Nielsen's update of the damping lam and its growth factor. Lowering lam by
    a fixed factor at every accepted step overshoots: the next trial is rejected,
    two kernel calls a step in compare's decay fits.

    Args:
        lam, growth: the damping and its growth factor.
        accepted: whether the step was taken.
        gain_ratio: actual / predicted decrease of the loss.
        xp: numpy or jax.numpy.

    Returns:
        (lam, growth): after an accepted step, lam lowered at most 4-fold for a good
        model (a poor one keeps or raises it) and growth 2; after a rejected one,
        lam * growth, and growth doubled.
    """
    where = branch(xp)
    down = xp.maximum(lam * xp.maximum(0.25, 1.0 - (2.0 * gain_ratio - 1.0) ** 3), 1e-12)
    return where(accepted, down, lam * growth), where(accepted, 2.0, 2.0 * growth)


class State(NamedTuple):
    """Where Levenberg-Marquardt stands: x (P,) the free parameters; r (N,) the
    residuals and J (N, P) their Jacobian there; f = r . r; grad (P,) the
    gradient of the loss there (as the evaluation gives it); lam, growth: the
    damping and its growth factor."""

    x: object
    r: object
    J: object
    f: object
    grad: object
    lam: object
    growth: object


class Step(NamedTuple):
    """What a step did: accepted; unresolved: its predicted gain was below the
    loss's rounding (the gradient judged it); delta (P,) the step tried; active
    (P,) the parameters it moved (the others held at their bound); gnorm: |grad
    loss| over them at the start, from J^T r."""

    accepted: object
    unresolved: object
    delta: object
    active: object
    gnorm: object


def start(x, evaluate, xp=np):
    """The `State` at x: the damping 1e-3, its growth 2.

    Args:
        x: (P,) free parameters.
        evaluate: x -> (r, J, f, grad), numpy or jax arrays.
        xp: numpy or jax.numpy.

    Returns:
        the `State`.
    """
    return State(x, *evaluate(x), xp.asarray(1e-3), xp.asarray(2.0))


def step(state, evaluate, *, bound=np.inf, floor=0.0, max_step=np.inf, xp=np):
    """One Levenberg-Marquardt trial from `state`, one evaluation.

    A parameter at |x| = bound whose descent direction points further out is held
    (an active bound): its column is ~0 there (tau = e^-40), and solving for it as
    well makes the other steps overshoot. Below the loss's rounding the loss cannot
    judge a step (the damping would rise in vain, an evaluation each time): there
    the gradient judges it.

    Args:
        state: the `State`.
        evaluate: x -> (r, J, f, grad); f = r . r, not finite where the model is not.
        bound: |x| is clipped to it.
        floor: `solve`'s floor of a column's scale, relative to the trace of J^T J.
        max_step: the longest step (|delta|), a longer one shortened to it.
        xp: numpy (on the host) or jax.numpy (traced, as the bootstrap runs it).

    Returns:
        (the next `State`: the trial's where accepted, else the start with the
        damping raised; the `Step`).
    """
    x, r, J, f, grad, lam, growth = state
    g = J.T @ r
    active = ~(((x <= -bound) & (g > 0)) | ((x >= bound) & (g < 0)))
    masked = lambda a: xp.where(active, a, 0.0)
    ga = masked(g)
    # A held parameter is masked (fixed shapes under jit), its row and column of A
    # the identity's: its delta is 0. Two copies of J, a gemm: numpy's product of an
    # array with its own transpose is BLAS's syrk, which rounds otherwise.
    A = masked(J).T @ masked(J) + xp.diag(xp.where(active, 0.0, 1.0))
    delta = solve(A, ga, lam, floor, xp)
    delta = delta / xp.maximum(1.0, xp.linalg.norm(delta) / max_step)
    trial = xp.clip(x + delta, -bound, bound)
    linear, gain = predicted(A, ga, delta)
    unresolved = linear <= ROUNDING * f
    r_t, J_t, f_t, grad_t = evaluate(trial)
    gnorm = 2.0 * xp.linalg.norm(ga)
    better = (xp.isfinite(f_t) & (f_t < f)) | (unresolved & (xp.linalg.norm(masked(grad_t)) < gnorm))
    where = branch(xp)
    gain_ratio = where(gain > 0, (f - f_t) / where(gain > 0, gain, 1.0), 1.0)
    lam, growth = damping(lam, growth, better, gain_ratio, xp)
    keep = lambda new, old: where(better, new, old)
    new = State(keep(trial, x), keep(r_t, r), keep(J_t, J), keep(f_t, f), keep(grad_t, grad), lam, growth)
    return new, Step(better, unresolved, delta, active, gnorm)


def levenberg_marquardt(ev, theta0, *, max_iter=100, xtol=1e-12, ftol=1e-12):
    """Levenberg-Marquardt (`step`) from the host, on an evaluator's residuals and
    Jacobian, with its stopping tests.

    Stops when an accepted step is below xtol (relative to theta), or when two
    accepted steps in a row lower the loss by less than ftol (relative): a
    parameter running to the edge of its range (tau -> 0 is theta -> -inf) takes
    full-size steps that no longer change the loss. Where neither the loss nor the
    gradient falls below the loss's rounding it stops too. That stop, and a damping
    above LAM_MAX (no step lowers the loss), count as converged only where the
    gradient passes the test of `minimize` (|grad loss| <= GRAD_TOL (1 + loss),
    over the parameters not held at the bound): else it is stuck, not converged.

    Args:
        ev: the evaluator (`objective.Evaluator`): free (mask of theta's free
            entries), ev(theta).r and .J (over the free entries), ev.grad(theta).
        theta0: (P,) the start, every parameter.
        max_iter: the most accepted steps (linearisations).
        xtol, ftol: the step and loss tolerances.

    Returns:
        (theta, iterations, converged).
    """
    free = ev.free
    theta = np.array(theta0, float)

    def at(x):
        t = theta.copy()
        t[free] = x
        return t

    def evaluate(x):
        t = at(x)
        e = ev(t)
        r, J = e.r, e.J
        return r, J, float(r @ r), ev.grad(t)

    state = start(theta[free], evaluate)
    it, flat = 1, 0
    while True:
        x, f, lam = state.x, state.f, state.lam
        state, s = step(state, evaluate, bound=THETA_MAX)
        if not s.accepted:
            if s.unresolved or lam > LAM_MAX:  # neither the loss nor the gradient falls: the optimum, or stuck
                return at(state.x), it, bool(s.gnorm <= GRAD_TOL * (1.0 + f))
            continue
        flat = flat + 1 if f - state.f <= ftol * f else 0
        if state.lam > LAM_MAX:  # a step taken at a damping that large is no sign of convergence
            return at(state.x), it, bool(np.linalg.norm(state.grad[s.active]) <= GRAD_TOL * (1.0 + state.f))
        if np.linalg.norm(s.delta) <= xtol * (np.linalg.norm(x) + xtol) or flat >= 2:
            return at(state.x), it, True
        if it == max_iter:
            return at(state.x), max_iter, False
        it += 1
