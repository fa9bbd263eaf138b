"""Scaling of Eq. 2 between SI inputs and the dimensionless variables."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike


class Scaled(NamedTuple):
    """Dimensionless description of a drop (all fields broadcast to one shape).

    The result of `scale`: Eq. 2's scales of length and time, and the drop in the
    model's tilde variables.

    Attributes:
        L: length scale pi rho d / (6 rho_g phi) [m].
        T: time scale sqrt(L / g) [s].
        h_tilde: drop height h / L (dimensionless, in units of L).
        v_tilde: impact speed v_i / sqrt(g L) = sqrt(2 h~) (dimensionless).
        nu: spin parameter omega d / v_i (dimensionless); 0 where h = 0 and
            omega = 0.
    """

    L: jnp.ndarray
    T: jnp.ndarray
    h_tilde: jnp.ndarray
    v_tilde: jnp.ndarray
    nu: jnp.ndarray


def length_scale(d: ArrayLike, rho: ArrayLike, rho_g: ArrayLike, phi: ArrayLike) -> jax.Array:
    """Length scale L = pi rho d / (6 rho_g phi) of Eq. 2.

    Args:
        d: sphere diameter [m].
        rho: sphere density [kg/m^3].
        rho_g: grain (material) density [kg/m^3].
        phi: packing fraction (dimensionless).

    Returns:
        L [m], of the broadcast shape of the arguments.
    """
    return jnp.pi * rho * d / (6.0 * rho_g * phi)


def scale(d: ArrayLike, rho: ArrayLike, rho_g: ArrayLike, phi: ArrayLike, h: ArrayLike, omega: ArrayLike,
          g: ArrayLike = 9.81) -> Scaled:
    """Eq. 2 for SI inputs: the scales and the dimensionless drop.

    nu is NaN-free and differentiable wherever h > 0 (see `spin_ratio`).

    Args:
        d: sphere diameter [m].
        rho: sphere density [kg/m^3].
        rho_g: grain (material) density [kg/m^3].
        phi: packing fraction (dimensionless).
        h: drop height above the free surface [m].
        omega: spin [rad/s]; 0 where h = 0.
        g: gravity [m/s^2].

    Returns:
        `Scaled`, its fields of the broadcast shape of the arguments.
    """
    L = length_scale(d, rho, rho_g, phi)
    h_tilde = h / L
    return Scaled(L, jnp.sqrt(L / g), h_tilde, jnp.sqrt(2.0 * h_tilde), spin_ratio(omega, d, h, g))


def impact_speed(h: ArrayLike, g: ArrayLike = 9.81) -> np.ndarray | jax.Array:
    """Impact speed v_i = sqrt(2 g h) of a sphere dropped from height h.

    numpy in, numpy out; jax arrays and tracers through jax.numpy.

    Args:
        h: drop height above the free surface [m].
        g: gravity [m/s^2].

    Returns:
        v_i [m/s], of the broadcast shape of the arguments.
    """
    return _xp(h, g).sqrt(2.0 * g * h)


def spin_ratio(omega: ArrayLike, d: ArrayLike, h: ArrayLike, g: ArrayLike = 9.81) -> np.ndarray | jax.Array:
    """Spin parameter nu = omega d / v_i, with v_i = sqrt(2 g h).

    nu is 0 where h = 0 (a drop laid on the surface, whose omega must be 0).
    numpy in, numpy out (no compiled op on the host); jax arrays and tracers
    through jax.numpy, with no infinite gradient at h = 0.

    Args:
        omega: spin [rad/s].
        d: sphere diameter [m].
        h: drop height above the free surface [m].
        g: gravity [m/s^2].

    Returns:
        nu (dimensionless), of the broadcast shape of the arguments.
    """
    xp = _xp(omega, d, h, g)
    moving = h > 0
    return xp.where(moving, omega * d / impact_speed(xp.where(moving, h, 1.0), g), 0.0)


def _xp(*a):
    return np if all(isinstance(v, (np.ndarray, np.generic, float, int)) for v in a) else jnp
