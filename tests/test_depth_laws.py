"""Forces other than the paper's: a friction that saturates with depth (Janssen-like)
and the forces on the immersed cross-section of a shallow sphere. Each solver
against the energy integral of its ODE (an independent root find, with scipy's
quadrature for the immersion), the Janssen law's limit for a long saturation
length, the derivatives against central differences of the oracles, the refusals."""

import math
import re

import jax
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

import jaxpen
from jaxpen._physics.depth_laws import ode_immersed_depth_tilde, ode_janssen_depth_tilde


def oracle_tilde(u0, Kv, Kz, lam):
    """delta~ of z'' = 1 - Kv v^2 - Kz lam (1 - exp(-z / lam)) from rest or impact
    (docs/physics.md): u = v^2 obeys du/dz = 2 (1 - Kv u - f(z)), linear in u, so
    u(z) e^(2 Kv z) = u0 + 2 E(2 Kv, z) - 2 Kz lam (E(2 Kv, z) - E(2 Kv - 1/lam, z)),
    E(a, z) = (e^(a z) - 1) / a, and the depth is its root (scipy's brentq)."""
    E = lambda a, z: np.expm1(a * z) / a if abs(a) > 1e-14 else z
    g = lambda z: u0 + 2 * E(2 * Kv, z) - 2 * Kz * lam * (E(2 * Kv, z) - E(2 * Kv - 1 / lam, z))
    hi = 1.0
    while g(hi) > 0:
        hi *= 2
    return brentq(g, 1e-300, hi, xtol=1e-300, rtol=1e-15, maxiter=500)


def oracle_si(d, rho, rho_g, phi, h, omega, Kv, Kz0, C, lam, g=9.81):
    """The SI depth [m] of the oracle: the scaling of Eq. 2, Kz(nu) = Kz0 (1 - C nu)."""
    L = math.pi / 6 * rho / (rho_g * phi) * d
    nu = omega * d / math.sqrt(2 * g * h)
    return L * oracle_tilde(2 * h / L, Kv, Kz0 * (1 - C * nu), lam / L)


def test_the_solver_meets_the_energy_integral_over_a_wide_range():
    rng = np.random.default_rng(7)
    n = 300
    u0 = np.exp(rng.uniform(np.log(1e-3), np.log(1e3), n))
    u0[:3] = 0.0  # laid on the surface
    Kv, Kz = np.exp(rng.uniform(np.log(0.05), np.log(3), n)), np.exp(rng.uniform(0.0, np.log(50), n))
    lam = (1 + np.exp(rng.uniform(np.log(0.02), np.log(20), n))) / Kz  # saturated friction 1.02 to 21 times gravity
    depth, _, ok = jax.jit(jax.vmap(ode_janssen_depth_tilde))(u0, Kv, Kz, lam)
    want = np.array([oracle_tilde(*a) for a in zip(u0, Kv, Kz, lam)])
    assert np.all(ok)
    np.testing.assert_allclose(depth, want, rtol=1e-10)  # the linear law's solver holds 1e-11 (docs/physics.md)


KW = dict(Kv=0.4, Kz0=7.0, C=0.05)
DROP = (0.02, 8000.0, 2500.0, 0.6)


def test_a_long_saturation_length_is_the_linear_law_and_a_short_one_goes_deeper():
    h = np.array([0.05, 0.2, 1.0])
    linear = np.asarray(jaxpen.penetration_depth(*DROP, h, 5.0, method="exact", **KW))
    long_ = np.asarray(jaxpen.penetration_depth(*DROP, h, 5.0, lam=1000.0, **KW))
    # the friction differs from Kz z by about Kz z^2 / (2 lam): the depth by less than delta / lam
    assert np.all(np.abs(long_ / linear - 1) < linear / 1000.0)
    short = [np.asarray(jaxpen.penetration_depth(*DROP, h, 5.0, lam=lam, **KW)) for lam in (0.1, 0.05, 0.02)]
    assert np.all(short[0] > linear) and np.all(np.diff(short, axis=0) > 0)
    for got, lam in zip(short, (0.1, 0.05, 0.02)):
        want = [oracle_si(*DROP, hh, 5.0, **KW, lam=lam) for hh in h]
        np.testing.assert_allclose(got, want, rtol=1e-10)


def test_its_derivatives_are_the_energy_integrals():
    """jax.grad of the depth in h, Kv, Kz0, C, lam and d against central differences
    (float64, relative step 1e-6) of the oracle."""
    x = dict(h=0.2, Kv=0.4, Kz0=7.0, C=0.05, lam=0.05, d=0.02)

    def depth(**kw):
        return jaxpen.penetration_depth(kw["d"], 8000.0, 2500.0, 0.6, kw["h"], 5.0, Kv=kw["Kv"], Kz0=kw["Kz0"],
                                        C=kw["C"], lam=kw["lam"])

    grads = jax.grad(lambda v: depth(**v))(x)
    for k, v in x.items():
        step = 1e-6 * v

        def f(t, k=k):
            y = x | {k: t}
            return oracle_si(y["d"], 8000.0, 2500.0, 0.6, y["h"], 5.0, y["Kv"], y["Kz0"], y["C"], y["lam"])

        fd = (f(v + step) - f(v - step)) / (2 * step)
        assert float(grads[k]) == pytest.approx(fd, rel=1e-6), k


@pytest.mark.parametrize("kw, message", [
    (dict(lam=-1.0), r"lam \(saturation length of a Janssen-like friction, m\) must be finite and > 0"),
    (dict(lam=0.001), r"Kz\(nu\) lam / L > 1"),
    (dict(lam=0.05, method="exact"), "no closed form"),
    (dict(lam=0.05, tau=0.1), "one at a time"),
    (dict(lam=0.05, immersion=True), "one at a time"),
    (dict(immersion=True, method="exact"), "no closed form"),
])
def test_what_it_refuses(kw, message):
    with pytest.raises(ValueError, match=message):
        jaxpen.penetration(*DROP, 0.1, 5.0, **KW, **kw)
    if "method" not in kw and len(kw) == 1:  # check=False: flagged, NaN
        out = jaxpen.penetration(*DROP, 0.1, 5.0, **KW, **kw, check=False)
        assert int(out.status) > 0 and np.isnan(float(out.depth))
        assert re.search(message, jaxpen.model.MESSAGES[int(out.status) - 1])


# ---- the forces on the immersed cross-section ------------------------------------------

def _fraction(z, R):
    x = min(max(z / R, 0.0), 1.0)
    return x * (2 - x), R * (x * x - x**3 / 3) + max(z - R, 0.0)  # s(z) and its integral S(z)


def immersed_oracle_tilde(u0, Kv, Kz, R):
    """delta~ of z'' = 1 - s(z) (Kv v^2 + Kz z), s the immersed fraction of the
    cross-section: u = v^2 obeys du/dz = 2 (1 - s Kv u - s Kz z), so
    u(z) e^(2 Kv S(z)) = u0 + 2 int_0^z (1 - s(t) Kz t) e^(2 Kv S(t)) dt (scipy's
    quad, split at z = R), and the depth is its root (brentq)."""
    def g(z):
        f = lambda t: (1 - _fraction(t, R)[0] * Kz * t) * math.exp(2 * Kv * _fraction(t, R)[1])
        return u0 + 2 * sum(quad(f, a, b, epsabs=0, epsrel=1e-13, limit=200)[0]
                            for a, b in ((0, min(z, R)), (min(z, R), z)) if b > a)
    hi = 1.0
    while g(hi) > 0:
        hi *= 2
    return brentq(g, 1e-12, hi, xtol=1e-300, rtol=1e-14, maxiter=500)


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
def test_the_immersed_solver_meets_the_energy_integral():
    rng = np.random.default_rng(3)
    n = 120
    u0 = np.exp(rng.uniform(np.log(1e-3), np.log(1e3), n))
    u0[:3] = 0.0
    Kv, Kz = np.exp(rng.uniform(np.log(0.05), np.log(3), n)), np.exp(rng.uniform(0.0, np.log(50), n))
    R = np.exp(rng.uniform(np.log(0.01), np.log(3), n))  # d / 2L = 3 rho_g phi / (pi rho): dense to light spheres
    depth, _, ok = jax.jit(jax.vmap(ode_immersed_depth_tilde))(u0, Kv, Kz, R)
    want = np.array([immersed_oracle_tilde(*a) for a in zip(u0, Kv, Kz, R)])
    assert np.all(ok)
    np.testing.assert_allclose(depth, want, rtol=1e-10)


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
@pytest.mark.parametrize("h", [0.0, 0.02, 0.3])
def test_immersion_deepens_a_light_sphere_and_its_derivatives_are_the_oracles(h):
    """The 80 mm sphere of density 1150 stops within its radius at small h: with the
    forces on its immersed part only it goes deeper, and d delta / d h and
    d delta / d rho meet central differences of the oracle (h = 0 included, where
    the solver takes the at-rest limit)."""
    d, rho_g, phi = 0.08, 2500.0, 0.6

    def oracle(h, rho):
        L = math.pi / 6 * rho / (rho_g * phi) * d
        return L * immersed_oracle_tilde(2 * h / L, KW["Kv"], KW["Kz0"], d / (2 * L))

    depth = lambda h, rho: jaxpen.penetration_depth(d, rho, rho_g, phi, h, 0.0, **KW, immersion=True)
    assert float(depth(h, 1150.0)) == pytest.approx(oracle(h, 1150.0), rel=1e-10)
    assert float(depth(h, 1150.0)) > float(jaxpen.penetration_depth(d, 1150.0, rho_g, phi, h, 0.0, **KW))
    g_h, g_rho = jax.grad(depth, argnums=(0, 1))(h, 1150.0)
    step = 1e-6
    fd_h = (oracle(h + step * 0.1, 1150.0) - oracle(max(h - step * 0.1, 0.0), 1150.0)) / (0.1 * step * (1 + (h > 0)))
    fd_rho = (oracle(h, 1150.0 * (1 + step)) - oracle(h, 1150.0 * (1 - step))) / (2 * step * 1150.0)
    assert float(g_h) == pytest.approx(fd_h, rel=1e-5) and float(g_rho) == pytest.approx(fd_rho, rel=1e-6)
