"""Spin laws chi(nu; params): Kz(nu) = Kz(0) (1 - |chi(nu)|).

A law is a name, the names of its parameters, and a pure function. The ODE only
sees Kz(nu), so adding a law touches nothing else. A law is valid where
|chi(nu)| < 1 (Kz > 0): outside that the projectile has no stopping point.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike


class SpinLaw(NamedTuple):
    """A spin law chi(nu; params), with Kz(nu) = Kz(0) (1 - |chi(|nu|)|).

    The built-in laws are in `jaxpen.SPIN_LAWS`; a law of one's own is a `SpinLaw`
    passed as `spin_law=`. It is valid where |chi(nu)| < 1 (Kz > 0): outside that
    the projectile has no stopping point.

    Attributes:
        name: the law's name, as used by `spin_law=`.
        params: the names of its parameters, in fit order (the built-in laws' C and
            chi_max are dimensionless).
        chi: function (nu, params: dict) -> chi, elementwise and differentiable;
            nu and chi are dimensionless.
        bounds: function nu_max -> {param: (lo, hi)}, the open interval a fit keeps
            each parameter in so that |chi| < 1 holds up to nu_max (hi may be inf).
        cache_key: what names this law's functions in jaxpen's export cache (the
            built-in laws' "law:<name>"); None, the default, for a law of the
            user's, whose kernels are then traced in each process (its name does
            not fix its functions, and it must never meet a built-in law's entries).
    """

    name: str
    params: tuple[str, ...]
    chi: Callable
    bounds: Callable
    cache_key: str | None = None


def _linear(nu, p):
    return p["C"] * nu


def _saturating(nu, p):
    # chi_max (1 - exp(-C nu / chi_max)): slope C at nu = 0 like the linear law,
    # monotone, and below chi_max < 1 for every nu, so Kz(nu) >= Kz0 (1 - chi_max) > 0.
    return p["chi_max"] * -jnp.expm1(-p["C"] * nu / p["chi_max"])


def _rational(nu, p):
    # C nu / (1 + C nu / chi_max): the same limits as the saturating law, but the
    # approach to chi_max is algebraic (slow) rather than exponential (fast).
    x = p["C"] * nu
    return x / (1.0 + x / p["chi_max"])


# C > 0 (spin deepens, as measured) and C nu_max < 1 (every drop stops).
def _linear_bounds(nu_max):
    return {"C": (0.0, 1.0 / nu_max)}


def _bounded(nu_max):
    return {"C": (0.0, float("inf")), "chi_max": (0.0, 1.0)}


LINEAR = SpinLaw("linear", ("C",), _linear, _linear_bounds, "law:linear")
SATURATING = SpinLaw("saturating", ("C", "chi_max"), _saturating, _bounded, "law:saturating")
RATIONAL = SpinLaw("rational", ("C", "chi_max"), _rational, _bounded, "law:rational")

SPIN_LAWS: dict[str, SpinLaw] = {law.name: law for law in (LINEAR, SATURATING, RATIONAL)}
"""The built-in spin laws chi(nu), {name: `SpinLaw`}: "linear" (chi = C nu, the
paper's, valid for C |nu| < 1), "saturating" (chi_max (1 - exp(-C nu / chi_max)))
and "rational" (C nu / (1 + C nu / chi_max)), both of slope C at nu = 0 and below
chi_max < 1, so that Kz(nu) > 0 at every spin. A `spin_law` argument takes a name of this table
or a `SpinLaw`."""


def builtin_name(law):
    """The name of a built-in law, else None: a law of the user's is never taken for
    a built-in one of the same name. A built-in law is the registered one or an equal
    copy (the same functions): jax rebuilds a law it passes on as a pytree, as
    `jax.custom_jvp` does with its nondiff arguments."""
    return law.name if SPIN_LAWS.get(law.name) == law else None


def get_spin_law(law: str | SpinLaw) -> SpinLaw:
    """The `SpinLaw` for a name (or the law itself).

    Args:
        law: the name of a built-in law (a key of `jaxpen.SPIN_LAWS`), or a
            `SpinLaw`, which is returned as it is.

    Returns:
        The `SpinLaw`.

    Raises:
        ValueError: for a name that is not a built-in law's, naming the choices.
    """
    if isinstance(law, SpinLaw):
        return law
    try:
        return SPIN_LAWS[law]
    except KeyError:
        raise ValueError(f"unknown spin_law {law!r}; choose one of {sorted(SPIN_LAWS)}") from None


def law_taking(law, params):
    """The `SpinLaw` for a name (or the law), checked to take exactly the parameter
    names of `params`: TypeError naming the missing and the unexpected ones."""
    law = get_spin_law(law)
    missing = [k for k in law.params if k not in params]
    extra = [k for k in params if k not in law.params]
    if missing or extra:
        raise TypeError(f"spin law {law.name!r} takes parameters {law.params}; missing {missing}, unexpected {extra}")
    return law


def kz_of_nu(Kz0: ArrayLike, nu: ArrayLike, law: SpinLaw, params: dict) -> jax.Array:
    """Kz(nu) = Kz0 (1 - |chi(|nu|)|), the spin-corrected frictional coefficient.

    The sense of rotation does not matter (the paper's absolute value).
    Elementwise and differentiable, as the law's chi.

    Args:
        Kz0: frictional coefficient Kz(0) without spin (dimensionless).
        nu: spin parameter omega d / v_i (dimensionless).
        law: the `SpinLaw` chi(nu).
        params: dict of the law's parameters, {name: value} (dimensionless).

    Returns:
        Kz(nu) (dimensionless), of the broadcast shape of Kz0, nu and the
            parameters; <= 0 where |chi(nu)| >= 1 (no stopping point).

    Raises:
        KeyError: when `params` lacks a parameter the law's chi reads.
    """
    return Kz0 * (1.0 - jnp.abs(law.chi(jnp.abs(nu), params)))
