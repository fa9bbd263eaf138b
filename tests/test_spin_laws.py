"""Spin laws beyond the paper's linear one, and the spin-decay model (no closed
form: checked against scipy on the same equations and against finite differences)."""

import jax
import numpy as np
import pytest
from conftest import central_differences
from scipy.integrate import solve_ivp

import jaxpen

BOUNDED = ["saturating", "rational"]


@pytest.mark.parametrize("name", BOUNDED)
def test_bounded_laws_match_linear_to_first_order_and_keep_kz_positive(name):
    law = jaxpen.model.get_spin_law(name)
    p = {"C": 0.08, "chi_max": 0.7}
    nu = np.array([1e-6, 1e-4])
    chi = np.asarray(law.chi(nu, p))
    # chi = C nu + O(nu^2): the relative gap shrinks linearly with nu.
    gap = np.abs(chi / (0.08 * nu) - 1)
    assert gap[1] < 1e-3 and gap[0] < 1e-5 and gap[0] < gap[1] / 50
    assert float(jax.grad(lambda x: law.chi(x, p))(0.0)) == pytest.approx(0.08, rel=1e-12)
    big = np.geomspace(1e-3, 1e3, 200)
    Kz = np.asarray(jaxpen.model.kz_of_nu(7.2, big, law, p))
    assert np.all(Kz > 0) and np.all(Kz >= 7.2 * (1 - 0.7) - 1e-12) and np.all(np.diff(Kz) <= 0)


def test_bounded_law_gives_a_stop_where_the_linear_law_has_none():
    # DEM conditions at omega = 418 rad/s: nu ~ 14, C nu ~ 1.13 for the linear law.
    args = (0.015, 7865.0, 2600.0, 0.554, 0.010, 418.0)
    with pytest.raises(ValueError, match=r"C \|nu\| < 1"):
        jaxpen.penetration_depth(*args, Kv=0.68, Kz0=26.84, C=0.08)
    depth = jaxpen.penetration_depth(*args, Kv=0.68, Kz0=26.84, C=0.08, chi_max=0.8, spin_law="saturating")
    assert np.isfinite(float(depth)) and float(depth) > 0


def _scipy_decay(u0, Kv, Kz0, nu0, rate, law, p):
    """Same equations as decay_model, integrated by scipy with a terminal event."""
    t_spin = nu0 / rate if rate > 0 else np.inf

    def rhs(t, y):
        nu = max(nu0 - rate * t, 0.0)
        Kz = Kz0 * (1 - abs(float(law.chi(nu, p))))
        return [y[1], 1 - Kv * y[1] ** 2 - Kz * y[0]]

    def stop(t, y):
        return y[1]

    stop.terminal, stop.direction = True, -1
    y0, t0 = [0.0, np.sqrt(u0)], 0.0
    if np.isfinite(t_spin):  # integrate the two smooth pieces separately
        first = solve_ivp(rhs, (0, t_spin), y0, method="DOP853", rtol=1e-12, atol=1e-14, events=stop)
        if first.status == 1:
            return first.y_events[0][0, 0]
        y0, t0 = first.y[:, -1], t_spin
    sol = solve_ivp(rhs, (t0, t0 + 100), y0, method="DOP853", rtol=1e-12, atol=1e-14, events=stop)
    assert sol.status == 1
    return sol.y_events[0][0, 0]


DECAY_CASES = [  # (d, rho, h, omega, tau) with rho_g = 2500, phi = 0.6
    (0.02, 14920.0, 0.057, 8.0, 0.02),
    (0.03, 7710.0, 0.002, 2.0, 0.05),
    (0.015, 7865.0, 0.01, 300.0, 3.0),
    (0.08, 1150.0, 0.008, 10.0, 0.001),
]


# a second law of the same comparison: slow tier
@pytest.mark.parametrize("name", ["linear", pytest.param("saturating", marks=pytest.mark.slow)])
def test_decay_matches_scipy_on_the_same_equations(name):
    law = jaxpen.model.get_spin_law(name)
    p = {"C": 0.06} if name == "linear" else {"C": 0.08, "chi_max": 0.8}
    d, rho, h, w, tau = (np.array(c) for c in zip(*DECAY_CASES))
    out = jaxpen.penetration(d, rho, 2500.0, 0.6, h, w, Kv=0.39, Kz0=7.2, tau=tau, spin_law=name, **p)
    L = np.asarray(out.L)
    u0 = 2 * h / L
    v = np.sqrt(u0)
    for i in range(len(d)):
        ref = _scipy_decay(u0[i], 0.39, 7.2, float(out.nu[i]), tau[i] / v[i], law, p)
        assert abs(float(out.depth_tilde[i]) / ref - 1) < 1e-7, i


def test_decay_reduces_to_constant_spin_as_torque_vanishes():
    d, rho, h, w, _ = (np.array(c) for c in zip(*DECAY_CASES))
    kw = dict(Kv=0.39, Kz0=7.2, C=0.06)
    const = np.asarray(jaxpen.penetration_depth(d, rho, 2500.0, 0.6, h, w, **kw))
    gaps = [np.max(np.abs(np.asarray(jaxpen.penetration_depth(d, rho, 2500.0, 0.6, h, w, tau=t, **kw)) / const - 1))
            for t in (1e-3, 1e-6, 0.0)]
    assert gaps[2] < 1e-10 and gaps[1] < 1e-6 and gaps[1] < gaps[0] / 100  # O(tau)


# the decay's derivatives compile programs of their own: slow tier (the fast tier keeps the
# decay's solve against scipy)
@pytest.mark.slow
def test_decay_gradients_match_finite_differences():
    d, rho, h, w, tau = DECAY_CASES[0]

    def f(Kv, Kz0, C, chi_max, tau_, h_, w_, **tol):
        return jaxpen.penetration_depth(d, rho, 2500.0, 0.6, h_, w_, Kv=Kv, Kz0=Kz0, C=C, chi_max=chi_max,
                                        tau=tau_, spin_law="saturating", **tol)

    x = (0.39, 7.2, 0.08, 0.8, tau, h, w)
    g = np.array(jax.grad(f, argnums=tuple(range(len(x))))(*x))
    fd = central_differences(lambda *a: f(*a, rtol=1e-13, atol=1e-13), x)  # at tight tolerance
    np.testing.assert_allclose(g, fd, rtol=1e-6)
    assert np.all(g[:2] < 0) and g[4] < 0 and g[5] > 0  # drag, torque reduce depth; height adds


# a second check of the decay's derivatives
@pytest.mark.slow
def test_decay_h_gradient_at_rest_in_both_modes():
    """Without spin the decay is idle, so at h = 0 the h-derivative with tau is the
    constant-spin model's analytic limit, in reverse mode too (no 0 * inf)."""
    f = lambda h, tau: jaxpen.penetration_depth(0.02, 8000.0, 2500.0, 0.6, h, 0.0, Kv=0.4, Kz0=7.0, C=0.05, tau=tau)
    want = jax.grad(lambda h: jaxpen.penetration_depth(0.02, 8000.0, 2500.0, 0.6, h, 0.0, Kv=0.4, Kz0=7.0,
                                                       C=0.05))(0.0)
    assert np.isfinite(want)
    np.testing.assert_allclose(jax.grad(f)(0.0, 0.5), want, rtol=1e-9)
    np.testing.assert_allclose(jax.jacfwd(f)(0.0, 0.5), want, rtol=1e-9)


def test_a_users_law_is_never_taken_for_a_built_in_of_its_name():
    """The designs pick their search map by the built-in law itself, and the kernel
    cache keys it the same way: a law of the user's named "linear" is not the linear law."""
    from jaxpen._physics.spin import builtin_name

    mine = jaxpen.SpinLaw("linear", ("C",), lambda nu, p: 2.0 * p["C"] * nu, jaxpen.SPIN_LAWS["linear"].bounds)
    assert builtin_name(mine) is None and mine.cache_key is None
    assert all(builtin_name(law) == name and law.cache_key == f"law:{name}"
               for name, law in jaxpen.SPIN_LAWS.items())
