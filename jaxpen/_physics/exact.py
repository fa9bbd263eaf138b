"""Closed-form depth of the constant-coefficient law (Eq. 3) via Lambert W.

With Kz constant along the trajectory, u = v~^2 obeys the linear ODE
du/dz~ = 2 (1 - Kv u - Kz z~), whose zero gives (derived in docs/physics.md)

    delta~ = 1/Kz + (1 + W0(xi)) / (2 Kv),
    xi = -(1 + r - r Kv u0) exp(-(1 + r)),   r = 2 Kv / Kz.

Near the branch point xi = -1/e (small Kv, small u0) the textbook form cancels
catastrophically, so everything here is written in p = 1 + W0(xi) and
q = 1 + e xi, which are computed without cancellation.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from .precision import check_x64

_HALLEY_STEPS = 5  # cubic convergence from the initial guesses: 4 reach full precision (tested), one spare


def _f_of_p(p):
    """1 - (1 - p) e^p, with a series where the direct form cancels (small p)."""
    series = p * p * (
        0.5 + p * (1 / 3 + p * (1 / 8 + p * (1 / 30 + p * (1 / 144 + p * (1 / 840 + p / 5760)))))
    )
    return jnp.where(jnp.abs(p) < 0.05, series, 1.0 - (1.0 - p) * jnp.exp(p))


@jax.custom_jvp
def one_plus_w0(q):
    """p = 1 + W0((q - 1)/e) for q >= 0, accurate to full relative precision.

    It solves f(p) = 1 - (1 - p) e^p = q by Halley's method; at q -> 0 (the branch
    point of W0) p ~ sqrt(2 q).
    """
    q = jnp.asarray(q, dtype=float)
    qs = jnp.maximum(q, 0.0)
    s = jnp.sqrt(2.0 * qs)
    near = s - s * s / 3.0 + 11.0 / 72.0 * s**3  # branch-point series of W0 + 1
    x = (qs - 1.0) / jnp.e
    lx = jnp.log1p(jnp.maximum(x, 0.0))
    far = 1.0 + lx * (1.0 - jnp.log1p(lx) / (2.0 + lx))  # Winitzki's approximation
    p = jnp.where(qs < 1.0, jnp.minimum(near, 1.0), far)
    for _ in range(_HALLEY_STEPS):
        ep = jnp.exp(p)
        F = _f_of_p(p) - qs
        F1 = p * ep
        F2 = (1.0 + p) * ep
        step = F / jnp.where(F1 == 0, 1.0, F1)
        p = jnp.maximum(p - step / (1.0 - 0.5 * step * F2 / jnp.where(F1 == 0, 1.0, F1)), 0.0)
    return jnp.where(q < 0, jnp.nan, p)


@one_plus_w0.defjvp
def _one_plus_w0_jvp(primals, tangents):
    (q,), (dq,) = primals, tangents
    p = one_plus_w0(q)
    # dp/dq = 1 / f'(p) = e^-p / p (implicit function theorem on f(p) = q).
    return p, dq * jnp.exp(-p) / p


_INV_E_HI = 0.36787944117144233  # float64 nearest to 1/e
_INV_E_LO = -1.2428753672788363e-17  # 1/e - _INV_E_HI


def lambertw0(x: ArrayLike) -> jax.Array:
    """Principal branch W0(x) of the Lambert W function, for real x >= -1/e.

    Accurate to full relative precision, near 0 (a Taylor series) and near the
    branch point x = -1/e (from `one_plus_w0`) too; differentiable.

    Args:
        x: argument (dimensionless), >= -1/e.

    Returns:
        W0(x), of the shape of x; NaN where x < -1/e.
    """
    x = jnp.asarray(x, dtype=float)
    # Near 0, p - 1 would lose relative precision: use the Taylor series there.
    series = x * (1.0 + x * (-1.0 + x * (1.5 + x * (-8.0 / 3.0 + x * 125.0 / 24.0))))
    # q = e (x + 1/e) with 1/e split in two doubles: x + hi is exact near the branch
    # point (Sterbenz), so q keeps its relative precision there.
    q = jnp.e * ((x + _INV_E_HI) + _INV_E_LO)
    return jnp.where(jnp.abs(x) < 1e-3, series, one_plus_w0(q) - 1.0)


def _expm1_minus_x(r):
    """e^r - 1 - r without cancellation at small r."""
    series = r * r * (0.5 + r * (1 / 6 + r * (1 / 24 + r * (1 / 120 + r * (1 / 720 + r / 5040)))))
    return jnp.where(jnp.abs(r) < 0.05, series, jnp.expm1(r) - r)


def exact_depth_tilde(u0: ArrayLike, Kv: ArrayLike, Kz: ArrayLike) -> jax.Array:
    """Dimensionless final depth delta~ of Eq. 3 with constant Kz (closed form).

    Args:
        u0: v~_i^2 = 2 h~ (dimensionless, >= 0).
        Kv: inertial drag coefficient (dimensionless, > 0).
        Kz: frictional coefficient Kz(nu) (dimensionless, > 0).
    Returns:
        delta~, same broadcast shape.

    Raises:
        PrecisionError: when JAX's float64 mode is off.
    """
    check_x64("jaxpen.model.exact_depth_tilde")
    r = 2.0 * Kv / Kz
    # q = 1 + e xi = e^-r [(e^r - 1 - r) + r Kv u0]; for r > 1 written without e^r,
    # which overflows (q -> 1, delta~ -> 1/Kz + 1/(2 Kv) as r -> inf).
    e = jnp.exp(-r)
    small = e * (_expm1_minus_x(jnp.minimum(r, 1.0)) + r * Kv * u0)
    large = -jnp.expm1(-r) - r * e + r * Kv * u0 * e
    q = jnp.where(r < 1.0, small, large)
    return 1.0 / Kz + one_plus_w0(q) / (2.0 * Kv)
