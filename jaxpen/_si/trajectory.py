"""The trajectory of a drop in SI units: z, v and a at given times after the
contact, with the stop time and the depth; broadcasting and the input checks of
`penetration`."""

from __future__ import annotations

import math
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._data.checks import finish, requirement
from .._physics.spin import SpinLaw
from .._physics.trajectory import decay_trajectory_tilde, trajectory_tilde
from .._runtime.batching import guard, is_traced, map_chunked, traced_batch
from .api import _CODE, MESSAGES, NO_EVENT, _describe, _input_status, decay_rate, named_inputs

BAD_TIME = requirement("t")
TRAJECTORY_MESSAGES: tuple[str, ...] = MESSAGES + (BAD_TIME,)
"""The reasons an entry of `jaxpen.trajectory` is invalid, by status code:
`Trajectory.status` s > 0 means ``TRAJECTORY_MESSAGES[s - 1]``: the codes of
`jaxpen.model.MESSAGES` (the drop's inputs, a spin law without stopping point, no
stop within the step budget), then a time that is not finite."""
_T_CODE = len(TRAJECTORY_MESSAGES)


class Trajectory(NamedTuple):
    """Result of `trajectory` (arrays of the broadcast shape of the drop's inputs and t).

    Every float field is differentiable (forward and reverse mode) in every input
    and parameter, t included. z and v are continuous in t; a jumps at the contact
    (t = 0) and at the stop. Where a derivative does not exist it is NaN: those of
    z, v, a and t_stop at h = 0, where they are infinite in h (delta's stay finite).
    status is an integer and has none.

    Attributes:
        z: depth below the free surface at time t [m], positive downward (negative
            above the surface, before the contact); delta from the stop on.
        v: speed at time t [m/s], positive downward; 0 from the stop on.
        a: acceleration at time t [m/s^2], positive downward: g in the free fall
            before the contact, g - v_i^2 / d1 at the contact (t = 0, the bed's
            side), 0 from the stop on (and while held before the release).
        t_stop: time from the contact to rest [s], the drop's (broadcast over t).
        delta: final depth [m], the drop's (broadcast over t).
        status: 0 where valid, else 1 + the index of the failed check in
            `TRAJECTORY_MESSAGES` (integer; only returned by
            `trajectory(..., check=False)`, where the float fields of a bad entry
            are NaN).
    """

    z: jnp.ndarray
    v: jnp.ndarray
    a: jnp.ndarray
    t_stop: jnp.ndarray
    delta: jnp.ndarray
    status: jnp.ndarray


def _drop_path(x, law, tol):
    """One drop: x holds scalars and its times "t" (1-D, SI). Returns the fields of
    `Trajectory` with z, v, a, status of t's shape, t_stop and delta scalars."""
    drop = {k: v for k, v in x.items() if k != "t"}
    status, xs, s, Kz = _input_status(drop, law)
    ok_in = status == 0
    Kz_s, nu_s = jnp.where(ok_in, Kz, 1.0), jnp.where(ok_in, jnp.abs(s.nu), 0.0)
    u0 = 2.0 * s.h_tilde
    bad_t = ~jnp.isfinite(x["t"])
    tt = jnp.where(bad_t, 0.0, x["t"]) / s.T
    if "tau" in drop:
        p = {k: xs.get(k, drop[k]) for k in law.params}
        Kz0_s = jnp.where(ok_in, xs["Kz0"], 1.0)
        r = decay_trajectory_tilde(u0, xs["Kv"], Kz0_s, nu_s, decay_rate(s.h_tilde, xs["tau"]), law, p, tt, tol=tol)
    else:
        r = trajectory_tilde(u0, xs["Kv"], Kz_s, tt, tol=tol)
    status = jnp.where(ok_in & ~r.ok, _CODE[NO_EVENT], status)
    entry = jnp.where(status > 0, status, jnp.where(bad_t, _T_CODE, 0))

    def nan(a, st):
        return jnp.where(st > 0, jnp.nan, a)

    speed = s.L / s.T  # sqrt(g L)
    return Trajectory(nan(s.L * r.z, entry), nan(speed * r.v, entry), nan(xs["g"] * r.a, entry),
                      nan(s.T * r.t_stop, status), nan(s.L * r.delta, status), entry)


def _entry_status(x, law):
    """The status of every (drop, time) entry before any solve, shape of x["t"]."""
    drops = _input_status({k: v for k, v in x.items() if k != "t"}, law)[0][:, None]
    return jnp.where(drops > 0, drops, jnp.where(jnp.isfinite(x["t"]), 0, _T_CODE))


def _impl(x, law, tol, check=False):
    """The drops of a flat batch: x holds 1-D arrays of one length (the drops) and
    "t", (drops, times per drop). check: guard the inputs, as `penetration` does."""
    if check:
        values = {k: (v if k == "t" else v[:, None]) for k, v in x.items()}
        g = guard(_entry_status(x, law), TRAJECTORY_MESSAGES, values=values, where="trajectory: ")
        x = {k: g(v) for k, v in x.items()}
    return map_chunked(partial(_drop_path, law=law, tol=tol), x)


_jitted, _traced = traced_batch(_impl, ("law", "tol", "check"))


def trajectory(
    d: ArrayLike, rho: ArrayLike, rho_g: ArrayLike, phi: ArrayLike, h: ArrayLike, omega: ArrayLike, t: ArrayLike, *,
    Kv: ArrayLike, Kz0: ArrayLike, g: ArrayLike = 9.81, spin_law: str | SpinLaw = "linear",
    tau: ArrayLike | None = None, rtol: float = 1e-12, atol: float = 1e-12, max_steps: int = 4096,
    check: bool = True, **spin_params: ArrayLike,
) -> Trajectory:
    """Depth, speed and acceleration of spheres dropped into a granular bed, at times t.

    The model of `penetration` (Eq. 3, or Eq. 8 with spin decay), which is Katsuragi
    and Durian's force law a = g - v^2 / d1 - (k / m) z with
    d1 = (pi / 6) (rho / (rho_g phi)) d / Kv and k = Kz rho_g phi g d^2. t is the
    time from the contact with the free surface, where the sphere arrives at
    v_i = sqrt(2 g h):

    - 0 <= t < t_stop: in the bed, from the dense interpolant of the ODE solve
      (Tsit5 at rtol, atol; at the defaults z within 1e-11 of delta of an
      independent integration, measured, and tested at 1e-9); a(0) = g - v_i^2 / d1.
    - t >= t_stop: at rest, z = delta, v = a = 0.
    - t < 0: before the contact, in free fall from rest at height h, released at
      t = -v_i / g: z = -h + g (t + v_i / g)^2 / 2, v = g t + v_i, a = g; before
      the release held at z = -h, v = a = 0.

    Every array argument broadcasts numpy-style, t with the drop's inputs (e.g.
    inputs of shape (n, 1) and t of shape (m,) give (n, m)); each distinct drop is
    solved once, whatever the number of its times. Jitted and compiled once per
    shape; works under jax.jit, jax.vmap and derivatives.

    Args:
        d: sphere diameter [m], > 0.
        rho: sphere density [kg/m^3], > 0.
        rho_g: grain (material) density [kg/m^3], > 0.
        phi: packing fraction (dimensionless), in (0, 1).
        h: the height it is dropped from, above the free surface [m], >= 0.
        omega: spin relative to the bed [rad/s], 0 where h = 0.
        t: time after the contact [s], finite (negative before it).
        Kv: inertial drag coefficient (dimensionless), > 0, as in `penetration`.
        Kz0: frictional coefficient Kz(0) (dimensionless), > 0.
        g: gravity [m/s^2], > 0.
        spin_law: the law chi(nu), a name of `jaxpen.SPIN_LAWS` or a `SpinLaw`,
            with its parameters as keyword arguments (``**spin_params``).
        tau: None (default) for the paper's constant spin; else the dimensionless
            torque stress >= 0 of spin decay, as for `penetration`.
        rtol: the ODE step controller's relative tolerance (dimensionless).
        atol: the ODE step controller's absolute tolerance (dimensionless state).
        max_steps: the ODE's step budget (a count).
        check: True (default): bad input raises ValueError (concrete inputs) or an
            equinox runtime error (under jit/vmap/grad). False: nothing raises and
            `status` flags bad entries, whose values are NaN.
        **spin_params: the spin law's parameters (dimensionless), exactly those it
            takes, as for `penetration` (linear: ``C`` >= 0, chi = C nu).

    Returns:
        `Trajectory` with fields of the broadcast shape.

    Raises:
        PrecisionError: when JAX's float64 mode is off.
        ValueError: with check=True and concrete inputs, for the first bad entry
            (an invalid input as `penetration` refuses it, a time that is not
            finite, a spin law without stopping point, or no stop within
            max_steps), naming its index and values; also for an empty batch, an
            unknown spin_law name, or inputs whose shapes do not broadcast.
        TypeError: when ``**spin_params`` misses a parameter of the spin law or
            names one it does not take.
    """
    law, named, tol = named_inputs("trajectory", dict(d=d, rho=rho, rho_g=rho_g, phi=phi, h=h, omega=omega, g=g,
                                                      Kv=Kv, Kz0=Kz0), spin_law, spin_params, tau,
                                   (rtol, atol, max_steps))
    traced = is_traced(named) or is_traced(t)
    xp = jnp if traced else np  # concrete inputs: numpy, so that no shape compiles an eager op
    arrays = xp.broadcast_arrays(*(xp.asarray(v, dtype=float) for v in named.values()))
    times = xp.asarray(t, dtype=float)
    drop_shape = arrays[0].shape
    shape = np.broadcast_shapes(drop_shape, times.shape)
    n_drops, n = math.prod(drop_shape), math.prod(shape)
    if n == 0:
        raise ValueError("trajectory: empty batch")
    # each drop's entries in a row of its own: (drops, times per drop)
    order = np.argsort(np.broadcast_to(np.arange(n_drops).reshape(drop_shape), shape).reshape(-1), kind="stable")
    back = np.argsort(order)
    flat = {k: a.reshape(-1) for k, a in zip(named, arrays, strict=True)}
    flat["t"] = xp.broadcast_to(times, shape).reshape(-1)[order].reshape(n_drops, n // n_drops)

    def entries(a):
        return a.reshape(-1)[back].reshape(shape)

    def per_drop(a):
        return xp.broadcast_to(a.reshape(drop_shape), shape)

    if traced:
        out = _traced(flat, law=law, tol=tol, check=check)
    else:
        out = jax.tree.map(np.asarray, _jitted(flat, law=law, tol=tol))
    out = Trajectory(*(entries(a) for a in out[:3]), *(per_drop(a) for a in out[3:5]), entries(out.status))
    if not traced:  # reshaped in numpy and device_put: an eager reshape compiles once per new shape
        out = jax.tree.map(jax.device_put, out)
    if not check:
        return out
    named["t"] = t
    return finish(out, TRAJECTORY_MESSAGES, lambda code, i, s: _describe(code, i, s, named, TRAJECTORY_MESSAGES,
                                                                         "entries"),
                  ("z", "v", "a", "t_stop", "delta"))
