"""Public SI-unit predictions: broadcasting, the input checks, the depth of one drop."""

from __future__ import annotations

from functools import cache, partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._data.checks import BENIGN, at_index, finish, how_many, invalid, requirement, value_at
from .._physics.depth_laws import ode_immersed_depth_tilde, ode_janssen_depth_tilde
from .._physics.exact import exact_depth_tilde
from .._physics.precision import check_x64
from .._physics.scaling import length_scale, scale
from .._physics.solve import Tolerances, ode_decay_depth_tilde, ode_depth_tilde
from .._physics.spin import SpinLaw, kz_of_nu, law_taking
from .._runtime import cache as _cache
from .._runtime.batching import across_devices, guard, is_traced, map_chunked, run_blocks, traced_batch
from .._runtime.xla import elemental

# The checked inputs, in the order of their status codes; omega also needs h > 0
# where it is nonzero (nu = omega d / v_i). The built-in laws' parameters are
# checked by the same table (C >= 0: chi enters as |chi|, so a negative C would
# act as -C); a user's law checks its own.
_CHECKED = ("d", "rho", "rho_g", "phi", "h", "omega", "g", "Kv", "Kz0", "tau", "C", "chi_max")
NO_STOP = "the spin law needs |chi(nu)| < 1 (linear law: C |nu| < 1), else Kz(nu) <= 0 and the sphere never stops"
NO_EVENT = "no stop (v = 0) found within the solver's step budget max_steps; raise max_steps or loosen rtol/atol"
LAM_INVALID = requirement("lam")
NO_HOLD = ("a saturating friction stops the sphere only where it can exceed its weight: Kz(nu) lam / L > 1 "
           "(with L the length scale), else the sphere sinks for ever")
MESSAGES: tuple[str, ...] = tuple(
    requirement(k, note=", and 0 when h = 0 (nu = omega d / v_i is undefined)" if k == "omega" else "")
    for k in _CHECKED) + (NO_STOP, NO_EVENT, LAM_INVALID, NO_HOLD)
"""The reasons a drop of `jaxpen.penetration` is invalid, by status code:
`Penetration.status` s > 0 means ``MESSAGES[s - 1]``.

First one requirement per checked input, in the order d, rho, rho_g, phi, h,
omega, g, Kv, Kz0, tau, C, chi_max (e.g. "d (sphere diameter, m) must be finite
and > 0"; omega must also be 0 where h = 0), then a spin law without stopping
point (|chi(nu)| >= 1, so Kz(nu) <= 0), no stop found within the solver's
step budget max_steps, and, for a friction that saturates with depth, an invalid
lam and a saturated friction too weak to stop the sphere. Each begins the text of the ValueError that
``check=True`` raises for concrete inputs."""
_CODE = {m: i + 1 for i, m in enumerate(MESSAGES)}  # status value of each message


class Penetration(NamedTuple):
    """Result of `penetration` (arrays of the broadcast input shape).

    Every float field is differentiable (forward and reverse mode) in every
    input and parameter; t_stop's derivative follows from the forward
    sensitivities at the stop, d t_stop/dq = -(dv/dq) / (dv/dt). Where a
    derivative does not exist it is NaN: t_stop's with method="exact", and its
    derivative in h at h = 0 (infinite there). status is an integer and has none.

    Attributes:
        depth: final depth delta [m].
        depth_tilde: final depth in units of the length scale, delta / L
            (dimensionless).
        t_stop: time from impact to rest [s]; NaN with method="exact", which has no
            stop time.
        nu: spin parameter omega d / v_i (dimensionless).
        Kz: frictional coefficient Kz(nu) (dimensionless).
        L: length scale [m].
        status: 0 where valid, else 1 + the index of the failed check in
            `jaxpen.model.MESSAGES` (integer; only returned by
            `penetration(..., check=False)`).
    """

    depth: jnp.ndarray
    depth_tilde: jnp.ndarray
    t_stop: jnp.ndarray
    nu: jnp.ndarray
    Kz: jnp.ndarray
    L: jnp.ndarray
    status: jnp.ndarray


def _input_status(x, law):
    """Status of the inputs of drops x (arrays of one shape, tau only when the spin
    decays), before any solve: 0, or the code of the first failed input check or of
    a law without stopping point. Also returns the inputs with bad values replaced
    by benign ones (so no NaN reaches a gradient), their scaling and Kz(nu)."""
    status = jnp.zeros(jnp.shape(x["d"]), jnp.int32)
    for code, key in reversed(list(enumerate(_CHECKED, 1))):
        if key not in x:
            continue
        bad = invalid(key, x[key], jnp.isfinite)
        if key == "omega":
            bad = bad | ((x["h"] == 0) & (x["omega"] != 0))
        status = jnp.where(bad, code, status)
    bad_inputs = status > 0
    xs = {k: jnp.where(bad_inputs, BENIGN[k], x[k]) for k in _CHECKED if k in x}
    s = scale(xs["d"], xs["rho"], xs["rho_g"], xs["phi"], xs["h"], xs["omega"], xs["g"])
    Kz = kz_of_nu(xs["Kz0"], s.nu, law, {k: xs.get(k, x[k]) for k in law.params})
    return jnp.where(~(Kz > 0) & ~bad_inputs, _CODE[NO_STOP], status), xs, s, Kz


def decay_rate(h_tilde, tau):
    """The rate d(-nu)/dt~ = tau / v~_i at which the spin parameter falls (see
    `decay_model`); 0 whenever v~_i = 0, where nu = 0."""
    # sqrt of a safe argument: d sqrt/dh is infinite at h = 0, and reverse mode
    # would multiply that by the zero cotangent of the unused branch (NaN)
    moving = h_tilde > 0
    return jnp.where(moving, tau / jnp.sqrt(2.0 * jnp.where(moving, h_tilde, 1.0)), 0.0)


def one_drop(x, law, method, tol):
    """One drop: x holds scalars (tau only when the spin decays)."""
    raw = scale(x["d"], x["rho"], x["rho_g"], x["phi"], x["h"], x["omega"], x["g"])
    status, xs, s, Kz = _input_status(x, law)
    p = {k: xs.get(k, x[k]) for k in law.params}
    # Benign values again where the law has no stopping point.
    ok_in = status == 0
    Kz_s, nu_s = jnp.where(ok_in, Kz, 1.0), jnp.where(ok_in, jnp.abs(s.nu), 0.0)
    u0 = 2.0 * s.h_tilde
    if "lam" in x:  # a friction that saturates with depth: its length, valid, and strong enough to stop
        bad = invalid("lam", x["lam"], jnp.isfinite)
        lam_s = jnp.where(bad, BENIGN["lam"], x["lam"]) / s.L
        status = jnp.where((status == 0) & bad, _CODE[LAM_INVALID], status)
        status = jnp.where((status == 0) & ~(Kz * lam_s > 1.0), _CODE[NO_HOLD], status)
        ok_in = status == 0
        Kz_s, lam_s = jnp.where(ok_in, Kz, 1.0), jnp.where(ok_in, lam_s, 2.0)
    if method == "exact":
        if "tau" in x or "lam" in x or "immersion" in x:
            raise ValueError("method='exact' has no closed form with spin decay (tau), a saturating friction "
                             "(lam) or immersion; use method='ode'")
        dt = exact_depth_tilde(u0, xs["Kv"], Kz_s)
        ts = dt * jnp.nan  # the closed form gives no stop time: NaN, and NaN derivatives
    elif method == "ode":
        if "lam" in x:
            dt, ts, ok = ode_janssen_depth_tilde(u0, xs["Kv"], Kz_s, lam_s, tol=tol)
        elif "immersion" in x:  # the sphere's radius over L: d / (2 L)
            dt, ts, ok = ode_immersed_depth_tilde(u0, xs["Kv"], Kz_s, 0.5 * xs["d"] / s.L, tol=tol)
        elif "tau" in x:
            Kz0_s = jnp.where(ok_in, xs["Kz0"], 1.0)
            dt, ts, ok = ode_decay_depth_tilde(u0, xs["Kv"], Kz0_s, nu_s, decay_rate(s.h_tilde, xs["tau"]), law, p,
                                               tol=tol)
        else:
            dt, ts, ok = ode_depth_tilde(u0, xs["Kv"], Kz_s, tol=tol)
        status = jnp.where((status == 0) & ~ok, _CODE[NO_EVENT], status)
    else:
        raise ValueError(f"method must be 'ode' or 'exact', got {method!r}")

    def nan(a):
        return jnp.where(status > 0, jnp.nan, a)

    return Penetration(nan(s.L * dt), nan(dt), nan(ts * s.T), raw.nu, Kz, s.L, status)


def _local(x, law, method, tol):
    """All drops of a flat batch on one device, in vmapped chunks."""
    return map_chunked(partial(one_drop, law=law, method=method, tol=tol), x)


@cache
def block_program():
    """(jitted program, compiler_options) of the concrete blocks, with the elemental
    emitters: they compile and run this program faster (see _xla)."""
    options = elemental()
    return jax.jit(_local, static_argnames=("law", "method", "tol"), compiler_options=options), options


def _evaluate_impl(x, law, method, tol, check=False):
    """All drops of a flat batch (dict of 1-D arrays of one length), split over
    every device when there are several (for traced input; see `_bucketed`).
    check: guard the inputs (see penetration)."""
    if check:
        # Guard the inputs too: under jit(grad) only values the backward pass needs
        # survive, and the solver needs these (a guard on the depth alone is
        # dropped there, and a bad drop's gradient would silently be 0). Here, not
        # in penetration: eager jax.grad would run its checks op by op, each a compile.
        g = guard(_input_status(x, law)[0], MESSAGES, values=x, where="penetration: ")
        x = {k: g(v) for k, v in x.items()}
    return across_devices(partial(_local, law=law, method=method, tol=tol), x)


_evaluate, _traced = traced_batch(_evaluate_impl, ("law", "method", "tol", "check"))


def _bucketed(flat, law, method, tol):
    """All drops of a concrete batch (numpy arrays), in padded blocks on the compute
    threads (`_runtime.batching.run_blocks`). With the ODE, the blocks hold drops of alike h~:
    the lanes of a block step in lockstep until its slowest drop stops, and a drop's
    step count follows its h~, so blocks sorted by h~ waste fewer steps. Each drop's
    numbers are its own."""
    static = dict(law=law, method=method, tol=tol)
    program, options = block_program()

    def h_tilde(f):
        return f["h"] / length_scale(f["d"], f["rho"], f["rho_g"], f["phi"])  # numpy in, numpy out

    def run(piece):
        return _cache.call("penetration", program, static, (piece,), list, options=options)

    out = run_blocks(flat, run, ("penetration", law, method, tol), sort_key=h_tilde if method == "ode" else None)
    return Penetration(*out)  # numpy: see penetration


def _describe(code, i, s, named, messages=MESSAGES, items="drops"):
    """The ValueError text of the first bad drop (or other of the `items` the
    status s counts; flat index i), its reason one of `messages`."""
    # values under jax.grad are tracers although the status is concrete: name those only
    vals = ", ".join(f"{k}=(traced)" if is_traced(v) else f"{k}={value_at(v, i, s.shape):.6g}"
                     for k, v in named.items())
    return f"{messages[code - 1]}{at_index(s, i)}: {vals}{how_many(s, 'are invalid', items)}"


def named_inputs(caller, drop, spin_law, spin_params, tau, tolerances):
    """(law, inputs by name, `Tolerances`) of a public call of a drop's solve, once
    float64 mode is checked: the spin law resolved and its parameters checked
    (`law_taking`), the drop's inputs followed by the law's parameters and, when
    given, tau. tolerances: (rtol, atol, max_steps)."""
    check_x64(f"jaxpen.{caller}")
    law = law_taking(spin_law, spin_params)
    named = {**drop, **spin_params}
    if tau is not None:
        named["tau"] = tau
    rtol, atol, max_steps = tolerances
    return law, named, Tolerances(float(rtol), float(atol), int(max_steps))


def penetration(
    d: ArrayLike, rho: ArrayLike, rho_g: ArrayLike, phi: ArrayLike, h: ArrayLike, omega: ArrayLike, *,
    Kv: ArrayLike, Kz0: ArrayLike, g: ArrayLike = 9.81, spin_law: str | SpinLaw = "linear",
    tau: ArrayLike | None = None, lam: ArrayLike | None = None, immersion: bool = False, method: str = "ode",
    rtol: float = 1e-12, atol: float = 1e-12, max_steps: int = 4096, check: bool = True, **spin_params: ArrayLike,
) -> Penetration:
    """Final depth and related quantities of spheres dropped into a granular bed.

    Every array argument broadcasts numpy-style; one call handles a batch, jitted
    and compiled once per shape, split across all JAX devices when there are several.

    Args:
        d: sphere diameter [m], > 0.
        rho: sphere density [kg/m^3], > 0.
        rho_g: grain (material) density [kg/m^3], > 0.
        phi: packing fraction (dimensionless), in (0, 1).
        h: drop height above the free surface [m], >= 0 (impact speed sqrt(2 g h)).
        omega: spin relative to the bed [rad/s]; must be 0 where h = 0.
        Kv: inertial drag coefficient of Eq. 3 / Eq. 8 (dimensionless), > 0.
        Kz0: frictional coefficient Kz(0) of Eq. 3 / Eq. 8 (dimensionless), > 0.
        g: gravity [m/s^2], > 0.
        spin_law: name of the law chi(nu) (see `jaxpen.SPIN_LAWS`), or a `SpinLaw`;
            its parameters are keyword arguments (``**spin_params``).
        tau: None (default) for the paper's constant spin; else the dimensionless
            torque stress >= 0 of spin decay: the spin falls at the constant rate
            d omega/dt = -tau g / d until it stops, and Kz follows
            nu(t) = omega(t) d / v_i (only with method="ode").
        lam: None (default) for the paper's friction, linear in depth; else the
            saturation length [m] > 0 of a Janssen-like friction: Kz z becomes
            Kz lam (1 - exp(-z / lam)), which stops the sphere only where
            Kz(nu) lam / L > 1 (only with method="ode", without tau).
        immersion: False (default) for the paper's point projectile; True: while
            the sphere's lowest point is less than its radius d/2 deep, its drag
            and friction act on the immersed part of its cross-section only, a
            fraction (z / R) (2 - z / R), R = d/2 (only with method="ode", without
            tau or lam; the inputs list it as immersion=1).
        method: "ode" (diffrax solve with a stopping event) or "exact" (Lambert-W
            closed form, valid because Kz(nu) is constant along a trajectory).
        rtol: relative tolerance of the ODE's step controller (dimensionless).
        atol: absolute tolerance of the ODE's step controller (dimensionless state).
        max_steps: the ODE's step budget (a count).
        check: if True (default) bad input raises ValueError (concrete inputs) or an
            equinox runtime error (under jit/vmap/grad); if False nothing raises and
            `status` flags bad drops, whose values are NaN.
        **spin_params: the spin law's parameters (dimensionless), exactly those it
            takes: linear: ``C`` >= 0, chi = C nu; saturating and rational:
            ``C`` >= 0 and ``chi_max`` in (0, 1].

    Returns:
        `Penetration` with fields of the broadcast shape.

    Raises:
        PrecisionError: when JAX's float64 mode is off.
        ValueError: with check=True and concrete inputs, for the first bad drop (an
            invalid input, a spin law without stopping point, |chi(nu)| >= 1, or no
            stop within max_steps), naming its index and values; also for an empty
            batch, a method other than "ode" or "exact", method="exact" with tau,
            lam or immersion, two of those together, or an unknown spin_law name.
        TypeError: when ``**spin_params`` misses a parameter of the spin law or
            names one it does not take.
    """
    law, named, tol = named_inputs("penetration", dict(d=d, rho=rho, rho_g=rho_g, phi=phi, h=h, omega=omega, g=g,
                                                       Kv=Kv, Kz0=Kz0), spin_law, spin_params, tau,
                                   (rtol, atol, max_steps))
    if sum((tau is not None, lam is not None, bool(immersion))) > 1:
        raise ValueError("spin decay (tau), a saturating friction (lam) and immersion: one at a time (their "
                         "combinations are not implemented)")
    if lam is not None:
        named["lam"] = lam
    if immersion:
        named["immersion"] = 1.0  # its presence picks the model
    traced = any(is_traced(v) for v in named.values())
    xp = jnp if traced else np  # concrete inputs: numpy, so that no shape compiles an eager op
    arrays = xp.broadcast_arrays(*(xp.asarray(v, dtype=float) for v in named.values()))
    shape = arrays[0].shape
    flat = {k: a.reshape(-1) for k, a in zip(named, arrays, strict=True)}
    if flat["d"].shape[0] == 0:
        raise ValueError("penetration: empty batch")
    if traced:
        out = _traced(flat, law=law, method=method, tol=tol, check=check)
        out = jax.tree.map(lambda a: a.reshape(shape), out)
    else:  # reshaped in numpy and device_put: an eager reshape or jnp.asarray compiles once per new shape
        out = jax.tree.map(lambda a: jax.device_put(a.reshape(shape)), _bucketed(flat, law, method, tol))
    if not check:
        return out
    return finish(out, MESSAGES, lambda code, i, s: _describe(code, i, s, named), ("depth", "depth_tilde", "t_stop"))


def penetration_depth(
    d: ArrayLike, rho: ArrayLike, rho_g: ArrayLike, phi: ArrayLike, h: ArrayLike, omega: ArrayLike, *,
    Kv: ArrayLike, Kz0: ArrayLike, g: ArrayLike = 9.81, method: str = "ode", **kwargs,
) -> jax.Array:
    """Final penetration depth delta [m]; see `penetration` for the arguments.

    The linear law's ``C`` (chi = C nu) is a keyword argument, like every spin-law
    parameter. Differentiable with jax.grad / jax.jacfwd in every argument.

    Args:
        d: sphere diameter [m], > 0.
        rho: sphere density [kg/m^3], > 0.
        rho_g: grain (material) density [kg/m^3], > 0.
        phi: packing fraction (dimensionless), in (0, 1).
        h: drop height above the free surface [m], >= 0.
        omega: spin relative to the bed [rad/s]; must be 0 where h = 0.
        Kv: inertial drag coefficient (dimensionless), > 0.
        Kz0: frictional coefficient Kz(0) (dimensionless), > 0.
        g: gravity [m/s^2], > 0.
        method: "ode" or "exact", as for `penetration`.
        **kwargs (Any): the other keyword arguments of `penetration` (``spin_law``,
            ``tau``, ``rtol``, ``atol``, ``max_steps``, ``check``) and the spin
            law's parameters (dimensionless), e.g. ``C``.

    Returns:
        The depth delta [m], an array of the broadcast input shape
        (`Penetration.depth`).

    Raises:
        PrecisionError: when JAX's float64 mode is off.
        ValueError: for bad input, as `penetration` raises it.
        TypeError: for missing or unexpected spin-law parameters.
    """
    return penetration(d, rho, rho_g, phi, h, omega, Kv=Kv, Kz0=Kz0, g=g, method=method, **kwargs).depth


