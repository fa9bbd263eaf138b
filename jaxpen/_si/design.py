"""Inverse design: the drop height, or the spin, that gives a target depth.

Both designs solve ``penetration_depth(...) = target`` for one unknown with the same
ODE depth as `jaxpen.penetration_depth` (method="ode"), so predicting the designed
drop gives the target back (to ~1e-11 relative; 1e-9 is guaranteed by the stopping
rule). Each drop runs, as a pure function of scalars (`design_kernel`):

1. a grid of depths over the whole admissible range of the unknown, in a variable
   that makes the depth smooth and the range finite (see `design_height` and
   `design_spin`), with no derivatives (`lax.stop_gradient`). It uses the
   closed-form depth (Lambert W0), which matches the ODE to ~1e-11, and the ODE only
   with spin decay (tau). It finds the reachable range, brackets the root, and
   detects a depth that is not monotone (`design_search`);
2. where the grid has an interior minimum, zoom passes onto it, so that targets
   just above the true minimum (in a dip between grid points) are still found;
3. `optimistix.root_find` with `optimistix.Bisection` on that bracket, with the
   default ``adjoint=optimistix.ImplicitAdjoint()``: derivatives of the design with
   respect to the target and every model argument come from the implicit function
   theorem at the root (one forward-sensitivity solve of the ODE), not from
   differentiating the bisection loop.

Batches are broadcast numpy-style, vmapped, and jitted once per shape, like
`penetration`. Both designs return a `Design` (`design_result`) for every
``check``; ``check`` says what a drop that cannot be designed does: raise a
`ValueError` (concrete inputs) stating the reachable range in mm, or a runtime
error naming the check and the drop under jit/vmap/grad
(`_runtime.batching.guard`); with ``check=False`` nothing raises and
`Design.status` says why. Designs far outside the model's validity warn (see
`design_height`), and a `Design` keeps the warnings.
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._data.checks import finish
from .._data.plausible import validity
from .._physics.precision import check_x64
from .._physics.solve import Tolerances
from .._physics.spin import SpinLaw, law_taking
from .._runtime import cache as _cache
from .._runtime.batching import bucket, is_traced, pad
from .design_kernel import evaluate, traced
from .design_result import TRACED, Design, describe

__all__ = ["Design", "design_height", "design_spin"]


def _run(kind, fixed, named, *, spin_law, tau, root, rtol, atol, max_steps, check, spin_params):
    """The `Design` of kind "height" or "spin" for the arguments `named` and `fixed`
    (by name; fixed: the one that is not the unknown), checked as `check` says."""
    law = law_taking(spin_law, spin_params)
    if root not in ("smallest", "largest"):
        raise ValueError(f"root must be 'smallest' or 'largest', got {root!r}")
    named = dict(named, **fixed, **spin_params)
    if tau is not None:
        named["tau"] = tau
    # Traced (under jit/vmap/grad): no ValueError can be raised, so the checks run
    # inside (`_runtime.batching.guard`), and no padding (an outer vmap would multiply it). Concrete:
    # numpy, so that no eager jax op compiles a program of its own.
    is_tr = any(is_traced(v) for v in named.values())
    xp = jnp if is_tr else np
    arrays = xp.broadcast_arrays(*(xp.asarray(v, dtype=float) for v in named.values()))
    shape = arrays[0].shape
    flat = {k: a.reshape(-1) for k, a in zip(named, arrays, strict=True)}
    n = flat["target"].shape[0]
    if n == 0:
        raise ValueError(f"design_{kind}: empty batch")
    if not is_tr:
        flat = pad(flat, bucket(n))  # copies of the first drop
    flat["largest"] = xp.full(flat["target"].shape, float(root == "largest"))
    static = dict(kind=kind, law=law, tol=Tolerances(float(rtol), float(atol), int(max_steps)),
                  guard=check and is_tr)
    if is_tr:  # guarded inside the kernel, on the values its derivatives need; nothing judged
        return jax.tree.map(lambda a: a[:n].reshape(shape), traced(flat, **static))
    r = _cache.call("design", evaluate, static, (flat,), lambda leaves: Design(*leaves))
    r = jax.tree.map(lambda a: jax.device_put(np.asarray(a)[:n].reshape(shape)), r)
    if check:
        r = finish(r, TRACED, lambda code, i, s: describe(kind, code, i, s, r, named))
    # check=False: the caller reads the search's findings, so its reachable range is judged too
    return _warned(r._replace(warnings=validity(kind, r, named, reach=not check)))


def _warned(r):
    """r, its warnings given through `warnings.warn` too (at the caller of the design)."""
    for w in r.warnings:
        warnings.warn(w, UserWarning, stacklevel=4)
    return r


def design_height(target: ArrayLike, d: ArrayLike, rho: ArrayLike, rho_g: ArrayLike, phi: ArrayLike,
                  omega: ArrayLike, *, Kv: ArrayLike, Kz0: ArrayLike, g: ArrayLike = 9.81,
                  spin_law: str | SpinLaw = "linear", tau: ArrayLike | None = None, root: str = "largest",
                  rtol: float = 1e-12, atol: float = 1e-12, max_steps: int = 4096, check: bool = True,
                  **spin_params: ArrayLike) -> Design:
    """Drop height h [m] whose predicted depth (`penetration_depth`, method="ode")
    equals `target`, for a sphere spinning at `omega`.

    Every array argument broadcasts numpy-style (one compile per batch size, padded
    to 8, 16, 32, ... drops). The result is a `Design` whatever ``check`` is, a
    pytree of arrays of the broadcast shape: ``design_height(...).value`` is the
    height, differentiable (jax.grad / jax.jacfwd / jax.jacrev, under jax.jit and
    jax.vmap) in every argument by the implicit function theorem at the root.

    The search. Heights run from the lowest admissible one to 100 m:

    - omega = 0: from h = 0, the sphere laid on the surface. The depth grows with h,
      so the reachable range is [depth at h = 0, depth at h = 100 m].
    - omega != 0: nu = omega d / sqrt(2 g h) grows without bound as h -> 0. With
      the linear law (chi = C nu, valid only for C nu < 1) the search starts at the
      height where C nu = 1 - 1e-3 (just above h* = (C omega d)^2 / (2 g)), where
      the depth is ~ 140 L (metres): it diverges at h*. With the bounded laws it
      starts at h = 1e-10 L (chi ~ chi_max there).
    - Above 100 m the model is out of its validity: the fall is no longer drag-free
      (a 25 mm steel sphere has a terminal speed of ~70 m/s in air, against
      sqrt(2 g h) = 44 m/s at 100 m), and impacts far above the ~6.5 m/s of the
      paper's experiments are not described by its drag law.

    The depth is evaluated on 64 points log-spaced in that range (in the distance to
    the singular height for the linear law). With spin it need not be monotone in h:
    from the singular end it falls while spin dominates, has a minimum, then rises
    with the impact energy, so a target above that minimum is reached at two
    heights. The last (largest-h) sign change on the grid is bisected, or the first
    with root="smallest"; an interior minimum is refined by zoom passes, so that
    targets in a dip between grid points are found too. `Design.n_roots`
    counts the heights found. (The smallest root is often a drop of microns, where
    spin does all the work; the largest is the "ordinary" drop.)

    Validity. A design is a prediction only where the model holds. It warns
    (`warnings.warn`, and `Design.warnings`) for a designed drop far outside the
    drops the model was made for, "far" meaning beyond twice the top of the
    published range: a depth over 20 d (impact experiments into dry grains stop
    within ~10 d; deeper stops are known only in beds whose friction stops growing
    with depth, unlike the model's depth-linear one), an impact speed sqrt(2 g h) over 13 m/s
    (the drag law was calibrated at 0.2 to 6.5 m/s), or |nu| over 30 (the largest
    published spinning drop: nu = 14.2). With check=False it also warns when the
    reachable range's top lies beyond 20 d: it is the model's depth there, not a
    depth any bed is known to give. Under jit/vmap/grad nothing is judged.

    Args:
        target: the wanted final depth delta [m], > 0.
        d: sphere diameter [m], > 0.
        rho: sphere density [kg/m^3], > 0.
        rho_g: grain (material) density [kg/m^3], > 0.
        phi: packing fraction (dimensionless), in (0, 1).
        omega: spin relative to the bed [rad/s] (0 allowed).
        Kv: inertial drag coefficient (dimensionless), > 0, as in `penetration`.
        Kz0: frictional coefficient Kz(0) (dimensionless), > 0.
        g: gravity [m/s^2], > 0.
        spin_law: name of the law chi(nu) (see `jaxpen.SPIN_LAWS`), or a `SpinLaw`;
            its parameters are keyword arguments (``**spin_params``).
        tau: None (default) for constant spin; else the dimensionless torque
            stress (>= 0) of spin decay, as in `penetration`.
        root: "largest" (default: the ordinary drop, on the branch that continues
            the omega = 0 one) or "smallest": which height to return where several
            give the target.
        rtol: relative tolerance of the ODE's step controller (dimensionless).
        atol: absolute tolerance of the ODE's step controller (dimensionless state).
        max_steps: the ODE's step budget (a count). The defaults of rtol, atol and
            max_steps match `penetration_depth`'s, so predicting the designed drop
            with them returns the target (to 1e-9 relative or better).
        check: True (default): a drop that cannot be designed (an invalid input, a
            target out of reach, no convergence) raises (see Raises). False:
            nothing raises; `Design.status` flags such drops, whose value and nu
            are NaN, and the warnings judge the reachable range too.
        **spin_params: the spin law's parameters (dimensionless), exactly those it
            takes: linear: ``C`` >= 0; saturating and rational: ``C`` >= 0 and
            ``chi_max`` in (0, 1].

    Returns:
        `Design` of the broadcast shape: `Design.value` the height h [m],
            `Design.nu` its spin ratio, the reachable depth range [m]
            (`Design.reach_lo`, `Design.reach_hi`) and the heights [m] where its
            ends lie (`Design.lo_at`, `Design.hi_at`), `Design.n_roots`,
            `Design.status` (0 everywhere with check=True) and `Design.warnings`.

    Raises:
        PrecisionError: when JAX's float64 mode is off.
        ValueError: with check=True and concrete inputs, for the first drop that
            cannot be designed, naming its index, its arguments and, for a target
            out of reach, the reachable range in mm: a target shallower than the
            depth at h = 0 (omega = 0) or than the minimum over h (omega != 0),
            deeper than the depth at 100 m and at the low end, a spin too large
            for the linear law below 100 m, or an invalid input. Whatever check
            is: for an empty batch, a root other than "smallest" or "largest", or
            an unknown spin_law name.
        jax.errors.JaxRuntimeError: with check=True under jit/vmap/grad, in place
            of that ValueError, at run time; the last line of its text is
            "ValueError: " and the check, with the drop's inputs (jaxlib's fast
            dispatch path raises it as a ValueError of the same text).
        TypeError: when ``**spin_params`` misses a parameter of the spin law or
            names one it does not take.
    """
    check_x64("jaxpen.design_height")
    return _run("height", dict(omega=omega), dict(target=target, d=d, rho=rho, rho_g=rho_g, phi=phi, g=g,
                                                   Kv=Kv, Kz0=Kz0),
                spin_law=spin_law, tau=tau, root=root, rtol=rtol, atol=atol, max_steps=max_steps, check=check,
                spin_params=spin_params)


def design_spin(target: ArrayLike, d: ArrayLike, rho: ArrayLike, rho_g: ArrayLike, phi: ArrayLike, h: ArrayLike,
                *, Kv: ArrayLike, Kz0: ArrayLike, g: ArrayLike = 9.81, spin_law: str | SpinLaw = "linear",
                tau: ArrayLike | None = None, root: str = "smallest", rtol: float = 1e-12, atol: float = 1e-12,
                max_steps: int = 4096, check: bool = True, **spin_params: ArrayLike) -> Design:
    """Spin omega >= 0 [rad/s] whose predicted depth (`penetration_depth`,
    method="ode") at drop height `h` > 0 [m] equals `target` [m].

    Broadcasts, jits, vmaps and differentiates as `design_height`, and returns a
    `Design` the same way whatever ``check`` is.

    The search variable maps onto the law's whole valid range of nu = omega d / v_i:
    t = -log(1 - chi / chi_sup) from 0 (no spin) to t_max:

    - linear (chi = C nu, valid only for C nu < 1, so chi_sup = 1): C nu = 1 - e^-t,
      up to C nu = 1 - 1e-3 (the depth diverges at nu = 1/C, beyond which the law is
      invalid; closer to it the depths are tens of metres and more, and the ODE
      needs ever more steps);
    - saturating: nu = chi_max t / C, up to t = 40 (chi = chi_max to rounding);
    - rational: nu = (chi_max / C) (e^t - 1), up to t = 36 (chi = chi_max (1 - 2e-16));
    - any other registered law: nu = e^t - 1 up to nu = 1e6.

    The depth is evaluated on 32 points of t, the root bracketed (the smallest spin,
    or the largest with root="largest", should the depth not be monotone) and
    bisected. Designs far outside the model's validity warn as in `design_height`
    (the linear law's reachable range runs to C nu = 1 - 1e-3, metres deep).

    Args:
        target: the depth delta [m] to reach, > 0.
        d: diameter of the sphere [m], > 0.
        rho: density of the sphere [kg/m^3], > 0.
        rho_g: density of the grains' material [kg/m^3], > 0.
        phi: the bed's packing fraction (dimensionless), in (0, 1).
        h: drop height above the free surface [m], > 0 (a drop: spin acts through
            nu = omega d / sqrt(2 g h)).
        Kv: the drag coefficient (dimensionless), > 0.
        Kz0: the friction coefficient without spin, Kz(0) (dimensionless), > 0.
        g: gravitational acceleration [m/s^2], > 0.
        spin_law: the law chi(nu), by name (one of `jaxpen.SPIN_LAWS`) or as a
            `SpinLaw`; its parameters go in ``**spin_params``.
        tau: spin decay, as in `penetration`: None (default) keeps the spin
            constant; a number is the dimensionless torque stress (>= 0).
        root: "smallest" (default) or "largest": which spin to return where
            several give the target.
        rtol: the ODE step controller's relative tolerance (dimensionless).
        atol: the same controller's absolute tolerance (dimensionless state).
        max_steps: the ODE's step budget (a count); the defaults match
            `penetration_depth`'s, as in `design_height`.
        check: True (default): a drop that cannot be designed raises (see
            Raises). False: nothing raises; `Design.status` flags such drops,
            whose value and nu are NaN, and the warnings judge the reachable range
            too.
        **spin_params: the spin law's parameters (dimensionless), exactly those it
            takes: linear: ``C`` > 0 (without it spin does nothing); saturating
            and rational: ``C`` > 0 and ``chi_max`` in (0, 1].

    Returns:
        `Design` of the broadcast shape: `Design.value` the spin omega [rad/s],
            `Design.nu` its spin ratio, the reachable depth range [m]
            (`Design.reach_lo`, `Design.reach_hi`) and the spins [rad/s] where its
            ends lie (`Design.lo_at`, `Design.hi_at`), `Design.n_roots`,
            `Design.status` (0 everywhere with check=True) and `Design.warnings`.

    Raises:
        PrecisionError: if float64 (JAX's x64 mode) is switched off.
        ValueError: with check=True and concrete inputs, for the first drop that
            cannot be designed, naming its index, its arguments and, for a target
            out of reach, the reachable range in mm: "spin only deepens" for a
            target shallower than the depth at omega = 0; deeper than the law
            allows (saturating laws: the depth at nu -> infinity, where Kz = Kz0
            (1 - chi_max); linear law: the depth at C nu = 1 - 1e-3, the law being
            invalid beyond nu = 1/C); or an invalid input. Whatever check is: for
            an empty batch, a root other than "smallest" or "largest", or an
            unknown spin_law name.
        jax.errors.JaxRuntimeError: with check=True under jit/vmap/grad, in place
            of that ValueError, at run time (as `design_height`).
        TypeError: for ``**spin_params`` without a parameter the law takes, or
            with one it does not.
    """
    check_x64("jaxpen.design_spin")
    return _run("spin", dict(h=h), dict(target=target, d=d, rho=rho, rho_g=rho_g, phi=phi, g=g, Kv=Kv, Kz0=Kz0),
                spin_law=spin_law, tau=tau, root=root, rtol=rtol, atol=atol, max_steps=max_steps, check=check,
                spin_params=spin_params)
