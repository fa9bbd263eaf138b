"""Eq. 3 with other forces than the paper's, for the same solver (`solve`): a
friction that saturates with depth (Janssen-like, `JANSSEN`), and the forces acting on
the immersed cross-section of a sphere not yet sunk by its radius (`IMMERSED`).
docs/physics.md derives both and the checks the tests use.
"""

import jax.numpy as jnp
from jax.typing import ArrayLike

from .solve import DEFAULT_TOL, Tolerances, _at_rest, _depth, _Model, _t_end


def janssen_friction(z, Kz, lam):
    """The friction of a Janssen-like bed, Kz lam (1 - exp(-z / lam)) (dimensionless,
    z and lam in units of L): Kz z near the surface, saturating at Kz lam deep down.
    Above the surface (z < 0, where only a trial stage of a large step goes) it is
    Kz z, continued with its slope: exp(-z / lam) would overflow there, and the
    NaN stall the step controller."""
    return jnp.where(z >= 0.0, -Kz * lam * jnp.expm1(-jnp.maximum(z, 0.0) / lam), Kz * z)


def _rhs_janssen(t, y, p):
    z, v = y
    Kv, Kz, lam = p
    return jnp.stack([v, 1.0 - Kv * v * v - janssen_friction(z, Kz, lam)])


def _janssen_window(p, v0):
    # Where the friction exceeds gravity by half its excess at saturation,
    # F - 1 >= (Kz lam - 1) / 2, the sphere decelerates at least that much, from
    # a speed below max(v0, the terminal speed 1 / sqrt(Kv)); above that depth the
    # window of the linear law, whose friction is larger, with a margin.
    Kv, Kz, lam = p[0], p[1], p[2]
    excess = jnp.maximum(Kz * lam - 1.0, 1e-12)
    return 2.0 * _t_end(Kv, Kz) + 4.0 * (v0 + 1.0 / jnp.sqrt(Kv) + lam) / excess


JANSSEN = _Model(_rhs_janssen, lambda p: p[1], at_rest=lambda z, p: _at_rest(p[0], z, janssen_friction(z, p[1], p[2])),
                 window=_janssen_window)


def immersed_fraction(z, R):
    """The immersed cross-section of a sphere of radius R whose lowest point is at
    depth z, over its full cross-section: (z / R) (2 - z / R) while z < R (the
    circle cut by the free surface), 1 beyond (dimensionless, z and R in one unit)."""
    x = jnp.clip(z / R, 0.0, 1.0)
    return x * (2.0 - x)


def _immersed_integral(z, R):
    """The integral of `immersed_fraction` from 0 to z >= 0."""
    x = jnp.clip(z / R, 0.0, 1.0)
    return R * (x * x - x**3 / 3.0) + jnp.maximum(z - R, 0.0)


def _rhs_immersed(t, y, p):
    z, v = y
    Kv, Kz, R = p
    return jnp.stack([v, 1.0 - immersed_fraction(z, R) * (Kv * v * v + Kz * z)])


IMMERSED = _Model(_rhs_immersed, lambda p: p[1],
                  at_rest=lambda z, p: _at_rest(p[0], _immersed_integral(z, p[2]),
                                                immersed_fraction(z, p[2]) * p[1] * z),
                  window=lambda p, v0: 2.0 * _t_end(p[0], p[1]) + 2.0 * jnp.sqrt(2.0 * p[2]) + p[2])


def ode_janssen_depth_tilde(u0: ArrayLike, Kv: ArrayLike, Kz: ArrayLike, lam: ArrayLike, *,
                            tol: Tolerances = DEFAULT_TOL) -> tuple:
    """Solve Eq. 3 with a friction that saturates with depth (Janssen-like) for one
    drop (scalars, dimensionless): z~'' = 1 - Kv v~^2 - Kz lam~ (1 - exp(-z~ / lam~)).

    As lam~ grows the friction tends to Eq. 3's Kz z~. The sphere stops only where
    the saturated friction exceeds gravity, Kz lam~ > 1.

    Args:
        u0: v~_i^2 = 2 h~ (>= 0).
        Kv: inertial drag coefficient (> 0).
        Kz: the spin-corrected frictional coefficient Kz(nu) (> 0).
        lam: the saturation length lam / L (> 0), with Kz lam > 1.
        tol: `Tolerances` (static).

    Returns:
        (delta~, t~_stop, ok), as `ode_depth_tilde` returns them.

    Raises:
        PrecisionError: when JAX's float64 mode is off.
    """
    return _depth(u0, jnp.stack([Kv, Kz, lam]), JANSSEN, tol)


def ode_immersed_depth_tilde(u0: ArrayLike, Kv: ArrayLike, Kz: ArrayLike, R: ArrayLike, *,
                             tol: Tolerances = DEFAULT_TOL) -> tuple:
    """Solve Eq. 3 with the forces on the immersed cross-section of the sphere for one
    drop (scalars, dimensionless): z~'' = 1 - s(z~) (Kv v~^2 + Kz z~), s the immersed
    fraction of the cross-section (`immersed_fraction`) while the sphere's lowest
    point is less than its radius R~ deep, 1 beyond.

    Args:
        u0: v~_i^2 = 2 h~ (>= 0).
        Kv: inertial drag coefficient (> 0).
        Kz: the spin-corrected frictional coefficient Kz(nu) (> 0).
        R: the sphere's radius over L, d / (2 L) = 3 rho_g phi / (pi rho) (> 0).
        tol: `Tolerances` (static).

    Returns:
        (delta~, t~_stop, ok), as `ode_depth_tilde` returns them.

    Raises:
        PrecisionError: when JAX's float64 mode is off.
    """
    return _depth(u0, jnp.stack([Kv, Kz, R]), IMMERSED, tol)
