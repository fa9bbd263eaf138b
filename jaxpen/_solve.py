"""Dimensionless penetration ODE (Eq. 3 / Eq. 8) solved with diffrax.

State y = (z~, v~); z~'' = 1 - Kv v~^2 - Kz z~ with Kz = Kz(0) (1 - |chi(nu)|)
constant along the trajectory (nu is built from the impact values). The solve
stops at the root of v~ on its down-crossing, located by a Newton root find on
the dense interpolant, so the depth is not tied to a step end.
"""

from typing import NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx



class Tolerances(NamedTuple):
    """Solver settings: relative/absolute tolerance of the PID step controller and of
    the event root find, and the step budget."""

    rtol: float = 1e-10
    atol: float = 1e-10
    max_steps: int = 4096


def _rhs(t, y, args):
    z, v = y
    Kv, Kz = args
    return jnp.stack([v, 1.0 - Kv * v * v - Kz * z])


def _stop_velocity(t, y, args, **kwargs):
    return y[1]


def _t_end(Kv, Kz):
    # Integration window, not a guess of the stop: weak drag stops within half a
    # period pi/sqrt(Kz); strong drag creeps at terminal speed to the stop, taking
    # ~ int dz sqrt(Kv / (1 - Kz z)) = 2 sqrt(Kv)/Kz. Twice both keeps the event
    # inside; a stop beyond it is reported as not found, never silently.
    return 2.0 * jnp.pi / jnp.sqrt(Kz) + 4.0 * jnp.sqrt(Kv) / Kz + 1.0


def _diffeqsolve(v0, Kv, Kz, tol, saveat, t1=None):
    """Solve from impact; with t1=None, up to the stop event (v = 0, down-crossing,
    Newton root find), else without event up to the given time."""
    ctrl = diffrax.PIDController(rtol=tol.rtol, atol=tol.atol)
    event = None if t1 is not None else diffrax.Event(
        _stop_velocity,
        root_finder=optx.Newton(rtol=tol.rtol * 1e-2, atol=tol.atol * 1e-2),
        direction=False,
    )
    return diffrax.diffeqsolve(
        diffrax.ODETerm(_rhs),
        diffrax.Tsit5(),
        t0=0.0,
        t1=_t_end(Kv, Kz) if t1 is None else t1,
        dt0=None,
        y0=jnp.stack([jnp.zeros_like(v0), v0]),
        args=(Kv, Kz),
        saveat=saveat,
        stepsize_controller=ctrl,
        event=event,
        adjoint=diffrax.ForwardMode(),
        max_steps=tol.max_steps,
        throw=False,
    )


def _solve_v0(v0, Kv, Kz, tol):
    sol = _diffeqsolve(v0, Kv, Kz, tol, diffrax.SaveAt(t1=True))
    ok = sol.result == diffrax.RESULTS.event_occurred
    return sol.ys[0, 0], sol.ts[0], ok


@eqx.filter_custom_jvp
def ode_depth_tilde(u0, Kv, Kz, *, tol=Tolerances()):
    """Solve Eq. 3 for one drop (scalars, dimensionless).

    Args:
        u0: v~_i^2 = 2 h~ (>= 0).
        Kv, Kz: coefficients (> 0); Kz is the spin-corrected Kz(nu).
        tol: `Tolerances` (static).
    Returns:
        (delta~, t~_stop, ok): final depth, stop time, and whether the stop event
        was found within the step budget. Where ok is False the numbers are
        meaningless and must be masked by the caller. Only delta~ carries
        derivatives; t~_stop is treated as a constant by autodiff.
    """
    return _solve_v0(jnp.sqrt(u0), Kv, Kz, tol)


@ode_depth_tilde.def_jvp
def _ode_depth_jvp(primals, tangents, *, tol=Tolerances()):
    # The Jacobian is built by forward mode through a solve and applied as a
    # linear map, so reverse mode (jax.grad) transposes that map instead of the
    # solver's while loop: grad and jacfwd both cost one forward sensitivity solve.
    u0, Kv, Kz = primals
    du0, dKv, dKz = (jnp.zeros_like(p) if t is None else t for p, t in zip(primals, tangents))
    v0 = jnp.sqrt(u0)

    out = _solve_v0(v0, Kv, Kz, tol)
    z, t_stop = out[0], jax.lax.stop_gradient(out[1])

    # Since v = 0 at the stop, d delta/dp = dz(t_stop)/dp at fixed t_stop: the
    # sensitivities come from a second solve to t_stop without the event, so no
    # root-finder derivative (with its runtime checks) enters the Jacobian.
    def depth_at_stop(a, b, c):
        return _diffeqsolve(a, b, c, tol, diffrax.SaveAt(t1=True), t1=t_stop).ys[0, 0]

    j_v0, j_Kv, j_Kz = jax.jacfwd(depth_at_stop, argnums=(0, 1, 2))(v0, Kv, Kz)
    # d delta/d u0 = (d delta/d v0) / (2 v0) is 0/0 at u0 = 0 (sphere laid on the
    # surface). There the limit follows from u(z) = v^2 obeying the linear ODE
    # du/dz = 2 (1 - Kv u - Kz z): d u(delta)/d u0 = exp(-2 Kv delta), divided by
    # -du/dz at the stop.
    at_rest = jnp.exp(-2.0 * Kv * z) / (2.0 * (Kz * z - 1.0))
    j_u0 = jnp.where(u0 > 0, j_v0 / (2.0 * jnp.where(u0 > 0, v0, 1.0)), at_rest)
    dz = j_u0 * du0 + j_Kv * dKv + j_Kz * dKz
    return out, (dz, jnp.zeros_like(out[1]), None)


def ode_trajectory_tilde(u0, Kv, Kz, *, n=200, tol=Tolerances()):
    """Trajectory of Eq. 3 up to the stop, on `n` equally spaced times.

    Returns (t~, z~, v~, ok), arrays of shape (n,) (ok is a scalar).
    """
    sol = _diffeqsolve(jnp.sqrt(u0), Kv, Kz, tol, diffrax.SaveAt(t1=True, dense=True))
    ts = jnp.linspace(0.0, sol.ts[0], n)
    ys = jax.vmap(sol.evaluate)(ts)
    return ts, ys[:, 0], ys[:, 1], sol.result == diffrax.RESULTS.event_occurred
