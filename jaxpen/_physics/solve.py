"""Dimensionless penetration ODE (Eq. 3 / Eq. 8) solved with diffrax.

State y = (z~, v~); z~'' = 1 - Kv v~^2 - Kz z~ with Kz = Kz(0) (1 - |chi(nu)|)
constant along the trajectory (nu is built from the impact values), or, with spin
decay, Kz following the falling nu(t) (`decay_model`). The solve stops at the root
of v~ on its down-crossing, located by Newton's method inside the last step, so
the depth is not tied to a step end. Derivatives come from the
same event-terminated solve with the forward sensitivity equations beside y.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache, partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .precision import check_x64
from .spin import SpinLaw, kz_of_nu


class Tolerances(NamedTuple):
    """Solver settings: the tolerances of the PID step controller and the step budget.

    A static argument of the solves (hashable): one compiled program per setting.

    Attributes:
        rtol: relative tolerance of the step controller (dimensionless).
        atol: absolute tolerance of the step controller, in the units of the
            dimensionless state (z~, v~).
        max_steps: the step budget, the most Runge-Kutta steps one solve tries (a
            count); a drop that has not stopped by then reports ok = False.
    """

    rtol: float = 1e-12
    atol: float = 1e-12
    max_steps: int = 4096


DEFAULT_TOL = Tolerances()


class _Model(NamedTuple):
    """An ODE for the solver: rhs(t, y, p) of y = (z~, v~), from y0 = (0, v~_i); p is
    a 1-D parameter array. kz_start(p) is the initial Kz (for the integration window
    and the at-rest derivative), jump(p) the kink time of a non-smooth right-hand
    side (or None); at_rest(z, p) d delta~ / d u0 at u0 = 0 for a drop that stops
    at z, where it is not Eq. 3's (`_depth_jvp`), and window(p, v0) the integration
    window where `_t_end`'s, made for Eq. 3's forces, is too short."""

    rhs: Callable
    kz_start: Callable
    jump: Callable | None = None
    at_rest: Callable | None = None
    window: Callable | None = None


def _rhs_constant(t, y, p):
    z, v = y
    Kv, Kz = p
    return jnp.stack([v, 1.0 - Kv * v * v - Kz * z])


CONSTANT = _Model(_rhs_constant, lambda p: p[1])


def _at_rest(Kv, drag_integral, force):
    """d delta~ / d u0 at u0 = 0: u = v~^2 obeys du/dz = 2 (1 - s(z) Kv u - F(z)), so
    d u(delta) / d u0 = exp(-2 Kv S(delta)), S the integral of s (z without
    immersion), divided by -du/dz = 2 (F(delta) - 1) at the stop."""
    return jnp.exp(-2.0 * Kv * drag_integral) / (2.0 * (force - 1.0))


@lru_cache  # one model per law: the jitted solve's static argument
def decay_model(law):
    """Eq. 8 with spin decay: p = (Kv, Kz0, nu_i, rate, *law params).

    nu(t) = omega(t) d / v_i falls at the constant rate `rate` (a Coulomb-like
    frictional torque) until it reaches 0, where it stays: nu = max(nu_i - rate t, 0),
    and Kz follows it, Kz = Kz0 (1 - |chi(nu(t))|)."""

    def kz(nu, p):
        return kz_of_nu(p[1], nu, law, {k: p[4 + i] for i, k in enumerate(law.params)})

    def rhs(t, y, p):
        z, v = y
        return jnp.stack([v, 1.0 - p[0] * v * v - kz(jnp.maximum(p[2] - p[3] * t, 0.0), p) * z])

    def jump(p):
        # The spin stops at t = nu_i / rate: a step ends there, so the kink in
        # Kz(t) costs no accuracy.
        return jnp.where(p[3] > 0, p[2] / jnp.where(p[3] > 0, p[3], 1.0), jnp.inf)

    return _Model(rhs, lambda p: kz(p[2], p), jump)


def _with_sensitivities(rhs):
    """The right-hand side of Y = [y | dy/dv0 | dy/dp | 0...] (2, >= 2 + P): y' =
    f(t, y, p) and the forward sensitivity equations S' = (df/dy) S + df/dp, each
    column by one jvp of f (padding columns have zero tangents and stay 0)."""

    def aug(t, Y, p):
        y, S = Y[:, 0], Y[:, 1:]
        dp = jnp.eye(S.shape[1], p.shape[0], k=-1)  # the v0 column has no p-tangent
        f, dS = jax.vmap(lambda s, e: jax.jvp(lambda a, b: rhs(t, a, b), (y, p), (s, e)),
                         in_axes=(1, 0), out_axes=(None, 1))(S, dp)
        return jnp.concatenate([f[:, None], dS], axis=1)

    return aug


def _state(Y):
    """y = (z~, v~) of a plain state, or of Y = [y | sensitivities]."""
    return Y if Y.ndim == 1 else Y[:, 0]


def _stop_velocity(t, y, args, **kwargs):
    return _state(y)[1]


def _first_column_rms(err):
    import optimistix as optx

    # The step size is chosen on y alone, so the sensitivities follow the steps of
    # the plain solve: the same depth with and without derivatives (to rounding).
    return optx.rms_norm(_state(err))


def _t_end(Kv, Kz):
    # Integration window, not a guess of the stop: weak drag stops within half a
    # period pi/sqrt(Kz); strong drag creeps at terminal speed to the stop, taking
    # ~ int dz sqrt(Kv / (1 - Kz z)) = 2 sqrt(Kv)/Kz. Twice both keeps the event
    # inside; a stop beyond it is reported as not found, never silently. (With spin
    # decay Kz only grows from its start value, so the window still holds.)
    return 2.0 * jnp.pi / jnp.sqrt(Kz) + 4.0 * jnp.sqrt(Kv) / Kz + 1.0


@lru_cache
def _dopri8(straight):
    """Dormand-Prince 8(7) with diffrax's tableau, as a diffrax solver whose 13
    stages are written out for XLA. diffrax's own Runge-Kutta runs its stages in a
    loop built for implicit and stiff solvers; on a two-state system that loop,
    not the arithmetic, is the cost. straight=True: the stages as straight-line
    code, which XLA fuses: 4x faster than that loop, and about a second more to
    compile (for the plain state of constant Kz, the batched depth). False: the
    stages in a `lax.scan` over a stage buffer, which compiles as fast as Tsit5's
    program and runs as fast (for the larger states with sensitivities, and the
    spin-decay law, whose right-hand side would be written out 13 times). The
    14th stage of diffrax's Dopri8 (its FSAL) only feeds a dense interpolant,
    which the depth does not use (`_solve_to_stop` keeps Tsit5 for trajectories)."""
    import diffrax

    tab = diffrax.Dopri8.tableau
    n = len(tab.b_sol) - 1
    if n != 13 or tab.b_sol[n] != 0 or tab.b_error[n] != 0:  # 14 stages, the last FSAL only
        raise RuntimeError(f"diffrax {diffrax.__version__}'s Dopri8 tableau is not the 14-stage one of diffrax 0.7 "
                           "that jaxpen's written-out step reads: install diffrax>=0.7.1,<0.8")
    A = np.zeros((n - 1, n))
    for i, row in enumerate(tab.a_lower[:n - 1]):
        A[i, :len(row)] = row
    c, b, e = (np.asarray(x[:n], float) for x in (tab.c, tab.b_sol, tab.b_error))

    def unrolled(f, t0, dt, y0):
        k = [f(t0, y0)]
        for ci, row in zip(c, A):
            k.append(f(t0 + ci * dt, y0 + dt * sum(w * kj for w, kj in zip(row, k) if w != 0)))
        y1 = y0 + dt * sum(w * kj for w, kj in zip(b, k) if w != 0)
        return y1, dt * sum(w * kj for w, kj in zip(e, k) if w != 0)

    def scanned(f, t0, dt, y0):
        def stage(K, x):
            i, row, ci = x
            return K.at[i + 1].set(f(t0 + ci * dt, y0 + dt * jnp.tensordot(row, K, 1))), None

        K = jnp.zeros((n,) + y0.shape, y0.dtype).at[0].set(f(t0, y0))
        K, _ = jax.lax.scan(stage, K, (jnp.arange(n - 1), A, c[:n - 1]))
        return y0 + dt * jnp.tensordot(b, K, 1), dt * jnp.tensordot(e, K, 1)

    class Dopri8(diffrax.AbstractAdaptiveSolver):
        term_structure = diffrax.AbstractTerm
        interpolation_cls = diffrax.LocalLinearInterpolation

        def order(self, terms):
            return 8

        def init(self, terms, t0, t1, y0, args):
            return None

        def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
            y1, err = (unrolled if straight else scanned)(lambda t, y: terms.vf(t, y, args), t0, t1 - t0, y0)
            return y1, err, dict(y0=y0, y1=y1), None, diffrax.RESULTS.successful

        def func(self, terms, t0, y0, args):
            return terms.vf(t0, y0, args)

    return Dopri8()


# Newton iterations on the step map after the first guess from y at the step end:
# one reaches ~1 ulp in t_stop (at rtol 1e-13, tests/test_solve.py), the
# second is margin for loose tolerances, whose longer steps start it further off.
NEWTON_STEPS = 2


def _on_unit_window(rhs):
    """rhs in the time s = t / T, args (p, T): dy/ds = T f(T s, y, p).

    diffrax rounds a step end to t1 within 100 ulp of it, and finds that bound
    with 100 chained nextafter ops on t1: per drop, a third of the ODE's
    compiled program. On the window s in [0, 1] they act on a constant. T is a constant of the solve
    (no derivative through it): the trajectory, the stop and the sensitivities
    are those of the ODE in t, whatever T is."""

    def unit(s, y, args):
        p, T = args
        return T * rhs(T * s, y, p)

    return unit


# jit: a program that solves the ODE in several places (depth, sensitivities, a
# new batch size) traces the diffrax solve once per process, not once per place
# (XLA inlines it).
@partial(jax.jit, static_argnames=("model", "tol", "sensitivities", "dense"))
def _solve_to_stop(model, v0, p, tol, sensitivities=False, dense=False):
    """Solve from impact to the stop (v = 0 on a down-crossing); with
    sensitivities, Y = [y | dy/dv0 | dy/dp]. Returns (t_stop, Y(t_stop), ok,
    steps, dense): steps the Runge-Kutta steps tried (accepted and rejected, the
    Newton steps not counted); dense is (diffrax solution, T) with dense, else
    None; y(t) is solution.evaluate(t / T).

    The solve runs on the integration window mapped onto s = t / T in [0, 1]
    (`_on_unit_window`). diffrax's event ends it at the end of the step in which
    v changes sign; the stop inside that step is then found by Newton's method
    on the solver's own step map from that end, s -> v(one solver step of size
    s), with dv/ds from the right-hand side. A full step is as accurate as the
    steps the controller accepted (more so than the dense interpolant), and
    these few steps (one loop) compile in half the time of diffrax's root find
    inside the event."""
    # imported when a solve is traced: a process that runs kept kernels only (a
    # warm command, _cache) never needs diffrax and its import time
    import diffrax
    import optimistix as optx

    check_x64("the ODE solve")
    T = _t_end(p[0], model.kz_start(p)) if model.window is None else model.window(p, v0)
    jump = None if model.jump is None else jnp.reshape(model.jump(p) / T, (1,))
    y0 = jnp.stack([jnp.zeros_like(v0), v0])
    rhs, norm = model.rhs, optx.rms_norm
    if sensitivities:
        rhs, norm = _with_sensitivities(rhs), _first_column_rms
        # dy0/dv0 = (0, 1), and y0 does not depend on p. The columns are padded to
        # a multiple of 4 (zero tangents): XLA's CPU loops ran an 8-column state
        # twice as fast as a 7-column one (measured, 1,024 drops).
        width = -(-(2 + p.shape[0]) // 4) * 4
        y0 = jnp.concatenate([y0[:, None], jnp.zeros((2, width - 1)).at[1, 0].set(1.0)], axis=1)
    args = (p, T)
    # An 8th-order pair takes about 11 steps a drop at rtol 1e-12, where Tsit5 takes
    # about 42 at 1e-10. A trajectory keeps Tsit5: its dense interpolant holds 1e-10
    # between step ends, Dopri8's over those long steps only 2e-9.
    solver = diffrax.Tsit5() if dense else _dopri8(straight=model == CONSTANT and not sensitivities)
    term = diffrax.ODETerm(_on_unit_window(rhs))
    sol = diffrax.diffeqsolve(
        term, solver, t0=0.0, t1=1.0, dt0=None, y0=y0, args=args,
        saveat=diffrax.SaveAt(t1=True, dense=dense),
        stepsize_controller=diffrax.PIDController(rtol=tol.rtol, atol=tol.atol, norm=norm, jump_ts=jump),
        event=diffrax.Event(_stop_velocity, direction=False),
        adjoint=diffrax.ForwardMode(), max_steps=tol.max_steps, throw=False,
    )
    ok = sol.result == diffrax.RESULTS.event_occurred
    s_end, y_end = sol.ts[0], sol.ys[0]

    def step(ds):
        s1 = s_end + ds
        return solver.step(term, s_end, s1, y_end, args, solver.init(term, s_end, s1, y_end, args), False)[0]

    plain = _on_unit_window(model.rhs)  # y alone, without the sensitivities

    def newton(ds, y):
        a = plain(s_end + ds, _state(y), args)[1]  # dv/ds < 0 at a down-crossing
        return ds - _stop_velocity(None, y, None) / jnp.where(a < 0, a, -1.0)

    def iterate(i, state):
        # The last pass only steps to the stop. Without a stop the numbers are
        # meaningless and masked by the caller, but kept finite: a NaN there would
        # reach gradients through the mask.
        ds, _ = state
        last = i == NEWTON_STEPS
        ds = jnp.where(last & ~(ok & jnp.isfinite(ds)), 0.0, ds)
        y = step(ds)
        return jnp.where(last, ds, newton(ds, y)), y

    # A loop, not unrolled: one copy of the step in the program (compiles faster).
    ds, y = jax.lax.fori_loop(0, NEWTON_STEPS + 1, iterate, (newton(0.0, y_end), y_end))
    return T * (s_end + ds), y, ok, sol.stats["num_steps"], (sol, T) if dense else None


def _solve_v0(model, v0, p, tol):
    t, y, ok, _, _ = _solve_to_stop(model, v0, p, tol)
    return y[0], t, ok


U0_REST = 1e-8  # u0 = 2 h~ below which d delta / d u0 is its limit at rest (see _depth_jvp)


@partial(jax.custom_jvp, nondiff_argnums=(2, 3))
def _depth(u0, p, model, tol):
    return _solve_v0(model, jnp.sqrt(u0), p, tol)


@_depth.defjvp
def _depth_jvp(model, tol, primals, tangents):
    # One solve of the state and its forward sensitivities, applied as a linear
    # map, so reverse mode (jax.grad) transposes that map instead of the solver's
    # while loop: grad and jacfwd both cost one solve.
    u0, p = primals
    du0, dp = tangents
    v0 = jnp.sqrt(u0)
    t, Y, ok, _, _ = _solve_to_stop(model, v0, p, tol, sensitivities=True)
    # Since v = 0 at the stop, d delta/dq = dz/dq at the (root-found) stop time:
    # its derivative drops out, and no root-finder derivative enters.
    z, j_v0, j_p = Y[0, 0], Y[0, 1], Y[0, 2:2 + p.shape[0]]
    out = (z, t, ok)
    # d delta/d u0 = (d delta/d v0) / (2 v0) is 0/0 at u0 = 0 (sphere laid on the
    # surface, so no spin either and Kz is constant). There the limit follows from
    # u(z) = v^2 obeying du/dz = 2 (1 - Kv u - Kz z): d u(delta)/d u0 = exp(-2 Kv
    # delta), divided by -du/dz at the stop. The depth is smooth in u0, so below
    # U0_REST the limit is closer (error ~ u0) than the quotient, whose solver error
    # (~1e-12) is divided by 2 v0.
    at_rest = _at_rest(p[0], z, model.kz_start(p) * z) if model.at_rest is None else model.at_rest(z, p)
    moving = u0 > U0_REST
    half_over_v0 = 0.5 / jnp.where(moving, v0, 1.0)
    j_u0 = jnp.where(moving, j_v0 * half_over_v0, at_rest)
    # The stop time: v(t_stop(q), q) = 0, so d t_stop/dq = -(dv/dq) / (dv/dt) there,
    # with dv/dt < 0 the deceleration at the stop. t_stop has a finite slope in
    # v0 = sqrt(u0), so d t_stop/d u0 diverges as u0 -> 0: NaN says so below U0_REST.
    a = model.rhs(t, Y[:, 0], p)[1]
    a = jnp.where(a < 0, a, jnp.nan)  # no down-crossing: no derivative
    t_u0 = jnp.where(moving, -Y[1, 1] * half_over_v0 / a, jnp.nan)
    t_p = -Y[1, 2:2 + p.shape[0]] / a
    return out, (j_u0 * du0 + j_p @ dp, t_u0 * du0 + t_p @ dp, np.zeros(jnp.shape(ok), jax.dtypes.float0))


def ode_depth_tilde(u0: ArrayLike, Kv: ArrayLike, Kz: ArrayLike, *, tol: Tolerances = DEFAULT_TOL) -> tuple:
    """Solve Eq. 3 for one drop (scalars, dimensionless).

    Args:
        u0: v~_i^2 = 2 h~ (>= 0).
        Kv: inertial drag coefficient (> 0).
        Kz: the spin-corrected frictional coefficient Kz(nu) (> 0).
        tol: `Tolerances` (static).

    Returns:
        (delta~, t~_stop, ok): final depth, stop time, and whether the stop event
            was found within the step budget. Where ok is False the numbers are
            meaningless and must be masked by the caller. delta~ and t~_stop carry
            derivatives (d t~_stop / d u0 is NaN at u0 = 0, where it is infinite).

    Raises:
        PrecisionError: when JAX's float64 mode is off.
    """
    return _depth(u0, jnp.stack([Kv, Kz]), CONSTANT, tol)


def ode_decay_depth_tilde(u0: ArrayLike, Kv: ArrayLike, Kz0: ArrayLike, nu0: ArrayLike, rate: ArrayLike,
                          law: SpinLaw, params: dict, *, tol: Tolerances = DEFAULT_TOL) -> tuple:
    """Solve Eq. 8 with spin decay for one drop (scalars, dimensionless).

    nu decreases from nu0 at `rate` = d(-nu)/dt~ until it reaches 0, where it
    stays, and Kz follows it: Kz = Kz0 (1 - |chi(nu(t~))|).

    Args:
        u0: v~_i^2 = 2 h~, as for `ode_depth_tilde` (dimensionless, >= 0).
        Kv: inertial drag coefficient (dimensionless, > 0).
        Kz0: frictional coefficient Kz(0) without spin (dimensionless, > 0).
        nu0: spin parameter at impact, omega d / v_i (dimensionless).
        rate: d(-nu)/dt~, the rate at which nu falls per unit of t~ = t / T
            (dimensionless, >= 0).
        law: the `SpinLaw` chi(nu) (static).
        params: dict of the law's parameters, {name: value} (dimensionless).
        tol: `Tolerances` (static).

    Returns:
        (delta~, t~_stop, ok), as `ode_depth_tilde` returns them.

    Raises:
        PrecisionError: when JAX's float64 mode is off.
        KeyError: when `params` lacks a parameter of the law.
    """
    p = jnp.stack([Kv, Kz0, nu0, rate] + [params[k] for k in law.params])
    return _depth(u0, p, decay_model(law), tol)


def ode_steps_tilde(u0: ArrayLike, Kv: ArrayLike, Kz: ArrayLike, *, tol: Tolerances = DEFAULT_TOL) -> tuple:
    """The steps the solver of `ode_depth_tilde` tries for one drop.

    Accepted and rejected steps both count (scalars, dimensionless inputs): the
    work a depth costs, for choosing a tolerance.

    Args:
        u0: v~_i^2 = 2 h~ (dimensionless, >= 0); this and the next three are the
            arguments of `ode_depth_tilde`.
        Kv: inertial drag coefficient (dimensionless, > 0).
        Kz: the spin-corrected frictional coefficient Kz(nu) (dimensionless, > 0).
        tol: `Tolerances` (static).

    Returns:
        (steps, ok): the Runge-Kutta steps tried (int) and whether the stop was
            found within the step budget (bool).

    Raises:
        PrecisionError: when JAX's float64 mode is off.
    """
    _, _, ok, steps, _ = _solve_to_stop(CONSTANT, jnp.sqrt(u0), jnp.stack([Kv, Kz]), tol)
    return steps, ok


def ode_trajectory_tilde(u0: ArrayLike, Kv: ArrayLike, Kz: ArrayLike, *, n: int = 200,
                         tol: Tolerances = DEFAULT_TOL) -> tuple:
    """Trajectory of Eq. 3 up to the stop, on `n` equally spaced times.

    The times run from impact (t~ = 0) to the stop t~_stop, and z~(t), v~(t) come
    from the solver's dense interpolant (Tsit5).

    Args:
        u0: impact speed squared, v~_i^2 = 2 h~ (dimensionless, >= 0).
        Kv: drag coefficient of Eq. 3 (dimensionless, > 0); u0, Kv and Kz are
            those of `ode_depth_tilde`.
        Kz: frictional coefficient Kz(nu) (dimensionless, > 0).
        n: the number of times (a Python int).
        tol: `Tolerances` (static).

    Returns:
        (t~, z~, v~, ok): times, depths and speeds, in units of T, L and sqrt(g L),
            arrays of shape (n,); ok (a scalar bool) as for `ode_depth_tilde`.

    Raises:
        PrecisionError: when JAX's float64 mode is off.
    """
    t_stop, _, ok, _, (sol, T) = _solve_to_stop(CONSTANT, jnp.sqrt(u0), jnp.stack([Kv, Kz]), tol, dense=True)
    ts = jnp.linspace(0.0, t_stop, n)
    ys = jax.vmap(sol.evaluate)(ts / T)
    return ts, ys[:, 0], ys[:, 1], ok
