"""Spin laws chi(nu; params): Kz(nu) = Kz(0) (1 - |chi(nu)|).

A law is a name, the names of its parameters, and a pure function. The ODE only
sees Kz(nu), so adding a law touches nothing else. A law is valid where
|chi(nu)| < 1 (Kz > 0): outside that the projectile has no stopping point.
"""

from typing import Callable, NamedTuple

import jax.numpy as jnp


class SpinLaw(NamedTuple):
    """name: as used by `spin_law=`; params: parameter names, in fit order;
    chi: function (nu, params: dict) -> chi, elementwise and differentiable;
    bounds: function nu_max -> {param: (lo, hi)}, the open interval a fit keeps
    each parameter in so that |chi| < 1 holds up to nu_max (hi may be inf)."""

    name: str
    params: tuple[str, ...]
    chi: Callable
    bounds: Callable


def _linear(nu, p):
    return p["C"] * nu


# C > 0 (spin deepens, as measured) and C nu_max < 1 (every drop stops).
LINEAR = SpinLaw("linear", ("C",), _linear, lambda nu_max: {"C": (0.0, 1.0 / nu_max)})

SPIN_LAWS = {law.name: law for law in (LINEAR,)}


def get_spin_law(law):
    """The `SpinLaw` for a name (or the law itself)."""
    if isinstance(law, SpinLaw):
        return law
    try:
        return SPIN_LAWS[law]
    except KeyError:
        raise ValueError(f"unknown spin_law {law!r}; choose one of {sorted(SPIN_LAWS)}") from None


def kz_of_nu(Kz0, nu, law, params):
    """Kz(nu) = Kz0 (1 - |chi(nu)|) for a `SpinLaw` and its parameter dict."""
    return Kz0 * (1.0 - jnp.abs(law.chi(nu, params)))
