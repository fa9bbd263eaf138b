"""The whole trajectory of a drop in the dimensionless variables: z~, v~ and a~ at
any times t~, before the contact, in the bed and after the stop.

In the bed (0 <= t~ < t~_stop) the state comes from the dense interpolant of the
event-terminated solve of `jaxpen._physics.solve` (Tsit5, the controller's
tolerances), and a~ from the model's right-hand side at that state. From the
stop on the sphere rests at z~ = delta~, v~ = a~ = 0. Before the contact (t~ < 0)
it falls freely from rest at height h~ = u0 / 2: released at t~ = -v~_i and held
at z~ = -h~ before that (z~ is positive downward from the free surface).

Derivatives: one solve of the state and its forward sensitivities (with the
dense interpolant of both), applied as a linear map (`jax.custom_jvp`), so that
reverse mode transposes the map, not the solver's loop, as for the depth.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .precision import check_x64
from .solve import CONSTANT, DEFAULT_TOL, U0_REST, Tolerances, _solve_to_stop, decay_model
from .spin import SpinLaw


class PathTilde(NamedTuple):
    """A trajectory in the dimensionless variables (the result of `trajectory_tilde`).

    Attributes:
        z: depth z~ = z / L below the free surface (positive downward) at each time.
        v: speed v~ = v / sqrt(g L) (positive downward) at each time.
        a: acceleration a~ = a / g at each time.
        delta: final depth delta~ (a scalar).
        t_stop: stop time t~_stop (a scalar).
        ok: whether the stop was found within the step budget (a scalar bool);
            where it is False the numbers are meaningless.
    """

    z: jax.Array
    v: jax.Array
    a: jax.Array
    delta: jax.Array
    t_stop: jax.Array
    ok: jax.Array


def _accel(model, t, y, p):
    return model.rhs(t, y, p)[1]


def _in_bed(model, sol, T, tc, p):
    """The state columns Y at the times tc (clipped into [0, t~_stop]) from the dense
    interpolant, and the right-hand side f = (v~, a~) there."""
    Y = jax.vmap(sol.evaluate)(tc / T)
    y = Y if Y.ndim == 2 else Y[:, :, 0]
    return Y, y, jax.vmap(lambda t, yy: model.rhs(t, yy, p))(tc, y)


@partial(jax.custom_jvp, nondiff_argnums=(3, 4))
def _path(u0, p, tt, model, tol):
    """(z~, v~, a~) at the times tt >= 0 (1-D), delta~, t~_stop, ok."""
    t_stop, y_stop, ok, _, (sol, T) = _solve_to_stop(model, jnp.sqrt(u0), p, tol, dense=True)
    before = tt < t_stop
    _, y, f = _in_bed(model, sol, T, jnp.clip(tt, 0.0, t_stop), p)
    return (jnp.where(before, y[:, 0], y_stop[0]), jnp.where(before, y[:, 1], 0.0), jnp.where(before, f[:, 1], 0.0),
            y_stop[0], t_stop, ok)


@_path.defjvp
def _path_jvp(model, tol, primals, tangents):
    u0, p, tt = primals
    du0, dp, dtt = tangents
    n = p.shape[0]
    v0 = jnp.sqrt(u0)
    t_stop, Y_stop, ok, _, (sol, T) = _solve_to_stop(model, v0, p, tol, sensitivities=True, dense=True)
    before = tt < t_stop
    tc = jnp.clip(tt, 0.0, t_stop)
    Y, y, f = _in_bed(model, sol, T, tc, p)
    # In the bed: dy/dq from the sensitivity columns (dy/du0 = (dy/dv0) / (2 v0):
    # infinite at u0 = 0, where a sphere laid on the bed gets NaN), and a~ = f(t, y, p)
    # differentiated through y and p; along t, (z, v, a)' = (v, a, jerk).
    half = jnp.where(u0 > 0, 0.5 / jnp.where(u0 > 0, v0, 1.0), jnp.nan)
    dy = Y[:, :, 1] * (half * du0) + Y[:, :, 2:2 + n] @ dp
    a_y = jax.vmap(jax.grad(partial(_accel, model), argnums=1), in_axes=(0, 0, None))(tc, y, p)
    a_p = jax.vmap(jax.grad(partial(_accel, model), argnums=2), in_axes=(0, 0, None))(tc, y, p)
    jerk = jax.vmap(lambda t, yy, fy: jax.jvp(lambda s, w: _accel(model, s, w, p), (t, yy), (1.0, fy))[1])(tc, y, f)
    # At the stop: d delta/dq = dz/dq there (v = 0), with the limit at rest for u0 ->
    # 0 (see solve._depth_jvp); d t_stop/dq = -(dv/dq) / (dv/dt).
    delta = Y_stop[0, 0]
    Kv, Kz = p[0], model.kz_start(p)
    moving = u0 > U0_REST
    half_stop = 0.5 / jnp.where(moving, v0, 1.0)
    j_u0 = jnp.where(moving, Y_stop[0, 1] * half_stop, jnp.exp(-2.0 * Kv * delta) / (2.0 * (Kz * delta - 1.0)))
    d_delta = j_u0 * du0 + Y_stop[0, 2:2 + n] @ dp
    a_stop = _accel(model, t_stop, Y_stop[:, 0], p)
    a_stop = jnp.where(a_stop < 0, a_stop, jnp.nan)  # no down-crossing: no derivative
    d_stop = jnp.where(moving, -Y_stop[1, 1] * half_stop / a_stop, jnp.nan) * du0 - (Y_stop[1, 2:2 + n] / a_stop) @ dp

    out = (jnp.where(before, y[:, 0], delta), jnp.where(before, y[:, 1], 0.0), jnp.where(before, f[:, 1], 0.0),
           delta, t_stop, ok)
    dz = jnp.where(before, dy[:, 0] + f[:, 0] * dtt, d_delta)
    dv = jnp.where(before, dy[:, 1] + f[:, 1] * dtt, 0.0)
    da = jnp.where(before, jnp.sum(a_y * dy, axis=1) + a_p @ dp + jerk * dtt, 0.0)
    return out, (dz, dv, da, d_delta, d_stop, np.zeros(jnp.shape(ok), jax.dtypes.float0))


def _full(u0, p, tt, model, tol):
    """`_path` at every time, the free fall before the contact (tt < 0) included."""
    tt = jnp.asarray(tt, dtype=float)
    z, v, a, delta, t_stop, ok = _path(u0, p, jnp.maximum(tt, 0.0), model, tol)
    # Free fall from rest at height h~ = u0 / 2, released at t~ = -v~_i: z~ = -h~ +
    # (t~ + v~_i)^2 / 2. Written so that no branch differentiates sqrt at 0.
    moving = u0 > 0
    vi = jnp.where(moving, jnp.sqrt(jnp.where(moving, u0, 1.0)), 0.0)
    since = jnp.maximum(tt + vi, 0.0)  # time since the release
    fall = tt < 0
    z = jnp.where(fall, 0.5 * since * since - 0.5 * u0, z)
    v = jnp.where(fall, since, v)
    a = jnp.where(fall, jnp.where(tt + vi >= 0, 1.0, 0.0), a)
    return PathTilde(z, v, a, delta, t_stop, ok)


def trajectory_tilde(u0: ArrayLike, Kv: ArrayLike, Kz: ArrayLike, t: ArrayLike, *,
                     tol: Tolerances = DEFAULT_TOL) -> PathTilde:
    """The trajectory of Eq. 3 (constant Kz) of one drop at the times t~.

    In the bed (0 <= t~ < t~_stop) from the solver's dense interpolant, from the
    stop on at rest (z~ = delta~, v~ = a~ = 0), and before the contact (t~ < 0) in
    free fall from rest at height u0 / 2 (released at t~ = -sqrt(u0), held at
    z~ = -u0 / 2 before that). At t~ = 0 the acceleration is the bed's,
    a~(0+) = 1 - Kv u0; the free fall's is 1. Differentiable in every argument, t
    included; z~ and v~ are continuous in t~, a~ jumps at the contact and at the stop.

    Args:
        u0: impact speed squared, v~_i^2 = 2 h~ (dimensionless, >= 0).
        Kv: inertial drag coefficient (dimensionless, > 0).
        Kz: frictional coefficient Kz(nu) (dimensionless, > 0).
        t: times t~ = t / T after the contact (dimensionless), a 1-D array.
        tol: `Tolerances` (static).

    Returns:
        `PathTilde`: z~, v~, a~ of t's shape; delta~, t~_stop, ok scalars. At
            u0 = 0 the path's derivatives in u0 are NaN (infinite), those of
            delta~ finite, those of t~_stop NaN.

    Raises:
        PrecisionError: when JAX's float64 mode is off.
    """
    check_x64("the trajectory solve")
    return _full(u0, jnp.stack([Kv, Kz]), t, CONSTANT, tol)


def decay_trajectory_tilde(u0: ArrayLike, Kv: ArrayLike, Kz0: ArrayLike, nu0: ArrayLike, rate: ArrayLike,
                           law: SpinLaw, params: dict, t: ArrayLike, *, tol: Tolerances = DEFAULT_TOL) -> PathTilde:
    """The trajectory of Eq. 8 with spin decay of one drop at the times t~.

    As `trajectory_tilde`, with Kz following nu(t~) = max(nu0 - rate t~, 0), the
    model of `jaxpen.model.ode_decay_depth_tilde`.

    Args:
        u0: impact speed squared, v~_i^2 = 2 h~ (dimensionless, >= 0).
        Kv: inertial drag coefficient (dimensionless, > 0).
        Kz0: frictional coefficient Kz(0) without spin (dimensionless, > 0).
        nu0: spin parameter at impact, omega d / v_i (dimensionless).
        rate: d(-nu)/dt~ (dimensionless, >= 0).
        law: the `SpinLaw` chi(nu) (static).
        params: dict of the law's parameters, {name: value} (dimensionless).
        t: times t~ after the contact (dimensionless), a 1-D array.
        tol: `Tolerances` (static).

    Returns:
        `PathTilde`, as `trajectory_tilde` returns it.

    Raises:
        PrecisionError: when JAX's float64 mode is off.
        KeyError: when `params` lacks a parameter of the law.
    """
    check_x64("the trajectory solve")
    p = jnp.stack([Kv, Kz0, nu0, rate] + [params[k] for k in law.params])
    return _full(u0, p, t, decay_model(law), tol)
