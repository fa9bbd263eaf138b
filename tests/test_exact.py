from decimal import Decimal, getcontext

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.special as sp
from conftest import scipy_depth_tilde

import jaxpen


def _w0_decimal(x):
    """W0 by Newton in 50-digit decimal arithmetic (scipy loses digits near -1/e)."""
    getcontext().prec = 50
    X = Decimal(float(x))
    w = Decimal(float(sp.lambertw(x).real))
    for _ in range(30):
        ew = w.exp()
        w -= (w * ew - X) / (ew * (w + 1))
    return float(w)


def test_lambertw0_near_branch_point():
    x = -1 / np.e + np.logspace(-14, -1, 40)
    ref = [_w0_decimal(v) for v in x]
    np.testing.assert_allclose(np.asarray(jaxpen.model.lambertw0(x)), ref, rtol=2e-15)


def test_lambertw0_matches_scipy_over_domain():
    x = np.concatenate([-np.logspace(-8, -0.45, 40), [0.0], np.logspace(-8, 12, 80)])
    w = np.asarray(jaxpen.model.lambertw0(x))
    np.testing.assert_allclose(w, sp.lambertw(x).real, rtol=1e-13, atol=1e-300)


def test_lambertw0_derivative():
    x = np.array([-0.3, -0.01, 0.5, 3.0, 1e4])
    w = sp.lambertw(x).real
    ref = w / (x * (1 + w))
    np.testing.assert_allclose(jax.vmap(jax.grad(jaxpen.model.lambertw0))(x), ref, rtol=1e-12)


@pytest.mark.parametrize("u0", [0.0, 0.3, 20.0, 200.0])
@pytest.mark.parametrize("Kv,Kz", [(0.39, 7.2), (0.05, 0.5), (2.0, 50.0), (0.68, 26.84)])
def test_exact_depth_against_scipy(u0, Kv, Kz):
    z, _ = scipy_depth_tilde(u0, Kv, Kz)
    assert abs(float(jaxpen.model.exact_depth_tilde(u0, Kv, Kz)) / z - 1) < 1e-10


@pytest.mark.parametrize("Kv", [1e-6, 1e-9, 1e-13])
@pytest.mark.parametrize("u0", [0.0, 1.0, 150.0])
def test_exact_depth_small_kv_limit(Kv, u0):
    Kz = 3.0
    limit = (1 + np.sqrt(1 + Kz * u0)) / Kz
    # First-order correction in Kv is O(Kv u0 / Kz^...) : bound the relative gap by 10 Kv (1 + u0).
    assert abs(float(jaxpen.model.exact_depth_tilde(u0, Kv, Kz)) / limit - 1) < 10 * Kv * (1 + u0) + 1e-14


def test_exact_depth_gradient_at_rest_is_its_limit():
    """At u0 = 0 (a sphere laid on the bed): u = v~^2 obeys du/dz~ = 2 (1 - Kv u - Kz z~),
    so d u(z~)/d u0 = exp(-2 Kv z~) and, at the stop, d delta~/d u0 = exp(-2 Kv delta~)
    / (2 (Kz delta~ - 1)); in Kv and Kz, central differences (1e-5 relative steps:
    truncation and rounding near 1e-10)."""
    f = jaxpen.model.exact_depth_tilde
    Kv, Kz = 0.39, 7.2
    g = jax.grad(f, argnums=(0, 1, 2))(0.0, Kv, Kz)
    delta = float(f(0.0, Kv, Kz))
    np.testing.assert_allclose(float(g[0]), np.exp(-2 * Kv * delta) / (2 * (Kz * delta - 1)), rtol=1e-12)
    for i, x in ((1, Kv), (2, Kz)):
        e = 1e-5 * x
        args = [0.0, Kv, Kz]
        hi, lo = list(args), list(args)
        hi[i], lo[i] = x + e, x - e
        np.testing.assert_allclose(float(g[i]), (float(f(*hi)) - float(f(*lo))) / (2 * e), rtol=1e-8)


@pytest.mark.parametrize("method", ["exact", "ode"])
def test_katsuragi_durian_depths(method):
    # 1-inch steel sphere into glass beads (Katsuragi & Durian 2007):
    # Kv = 0.81, Kz = 7.48, rho_g phi = 1520, rho = 8065.
    v = jnp.array([0.5, 1.0, 2.0, 3.0, 4.0])
    h = v**2 / (2 * 9.81)
    depth = jaxpen.penetration_depth(0.0254, 8065.0, 2533.333333, 0.6, h, 0.0, Kv=0.81, Kz0=7.48, C=0.0, method=method)
    np.testing.assert_allclose(np.asarray(depth) * 100, [2.41, 3.36, 5.02, 6.37, 7.50], rtol=5e-3)


@pytest.mark.parametrize("r", [0.999, 1.0, 1.001, 50.0, 800.0, 1e5])
def test_exact_depth_large_drag_ratio_is_finite_and_continuous(r):
    # r = 2 Kv / Kz beyond ~700 underflows exp(-r): the depth stays finite and
    # reaches the limit r -> inf, 1/Kz + 1/(2 Kv) (q -> 1, 1 + W0(0) = 1).
    Kv, u0 = 0.39, 2.0
    Kz = 2 * Kv / r
    got = float(jaxpen.model.exact_depth_tilde(u0, Kv, Kz))
    if r < 100:
        z, _ = scipy_depth_tilde(u0, Kv, Kz)
        assert abs(got / z - 1) < 1e-9
    else:
        assert abs(got / (1 / Kz + 1 / (2 * Kv)) - 1) < 1e-12
