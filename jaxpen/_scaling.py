"""Scaling of Eq. 2 between SI inputs and the dimensionless variables."""

from typing import NamedTuple

import jax.numpy as jnp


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
    v_i = jnp.sqrt(2.0 * g * jnp.where(h > 0, h, 1.0))  # where: no inf gradient at h = 0
    nu = jnp.where(h > 0, omega * d / v_i, 0.0)
    return Scaled(L, jnp.sqrt(L / g), h_tilde, jnp.sqrt(2.0 * h_tilde), nu)


def impact_speed(h, g=9.81):
    """v_i = sqrt(2 g h) [m/s] for h [m]."""
    return jnp.sqrt(2.0 * g * h)
