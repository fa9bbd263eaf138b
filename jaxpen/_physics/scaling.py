"""Scaling of Eq. 2 between SI inputs and the dimensionless variables."""

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np


class Scaled(NamedTuple):
    """Dimensionless description of a drop (all fields broadcast to one shape).

    L: length scale pi rho d / (6 rho_g phi) [m]; T: time scale sqrt(L/g) [s];
    h_tilde: h / L; v_tilde: v_i / sqrt(g L) = sqrt(2 h~); nu: omega d / v_i
    (0 where h = 0 and omega = 0).
    """

    L: jnp.ndarray
    T: jnp.ndarray
    h_tilde: jnp.ndarray
    v_tilde: jnp.ndarray
    nu: jnp.ndarray


def length_scale(d, rho, rho_g, phi):
    """L = pi rho d / (6 rho_g phi) [m], from d [m], rho, rho_g [kg/m^3], phi [1]."""
    return jnp.pi * rho * d / (6.0 * rho_g * phi)


def scale(d, rho, rho_g, phi, h, omega, g=9.81):
    """Eq. 2 for SI inputs: d, h [m]; rho, rho_g [kg/m^3]; phi [1]; omega [rad/s];
    g [m/s^2]. Returns `Scaled`. nu is NaN-free and differentiable wherever h > 0."""
    L = length_scale(d, rho, rho_g, phi)
    h_tilde = h / L
    return Scaled(L, jnp.sqrt(L / g), h_tilde, jnp.sqrt(2.0 * h_tilde), spin_ratio(omega, d, h, g))


def impact_speed(h, g=9.81):
    """v_i = sqrt(2 g h) [m/s] for h [m] and g [m/s^2]."""
    return _xp(h, g).sqrt(2.0 * g * h)


def spin_ratio(omega, d, h, g=9.81):
    """nu = omega d / v_i [1] for omega [rad/s], d, h [m], g [m/s^2]; 0 where h = 0
    (a drop laid on the surface, whose omega must be 0). numpy in, numpy out (no
    compiled op on the host); jax arrays and tracers through jax.numpy, with no
    infinite gradient at h = 0."""
    xp = _xp(omega, d, h, g)
    moving = h > 0
    return xp.where(moving, omega * d / impact_speed(xp.where(moving, h, 1.0), g), 0.0)


def _xp(*a):
    return np if all(isinstance(v, (np.ndarray, np.generic, float, int)) for v in a) else jnp
