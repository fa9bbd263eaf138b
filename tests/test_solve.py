"""The diffrax solve against independent oracles: the Lambert-W depth, scipy's
solve_ivp with a terminal event, central finite differences, the paper's numbers."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import PHI, RHO, RHO_G, D, central_differences, scipy_depth_tilde, si_from_tilde

import jaxpen

C = 0.08


def _grid():
    # Kv in [0.05, 2], Kz0 in [0.5, 50], h~ in [0, 100], nu up to 0.9 / C.
    rows = itertools.product([0.05, 0.3, 1.0, 2.0], [0.5, 4.0, 20.0, 50.0], [0.0, 0.01, 1.0, 20.0, 100.0],
                             [0.0, 2.0, 0.9 / C])
    Kv, Kz0, ht, nu = (np.array(c) for c in zip(*rows))
    nu = np.where(ht == 0, 0.0, nu)  # nu is undefined at h = 0
    h, omega = si_from_tilde(ht, nu)
    return Kv, Kz0, ht, nu, h, omega


GRID = _grid()


def _depth(h, omega, Kv, Kz0, method="ode", **kw):
    return jaxpen.penetration_depth(D, RHO, RHO_G, PHI, h, omega, Kv=Kv, Kz0=Kz0, C=C, method=method, **kw)


def test_ode_matches_exact_depth_over_grid():
    Kv, Kz0, ht, nu, h, omega = GRID
    ode = np.asarray(_depth(h, omega, Kv, Kz0))
    exact = np.asarray(_depth(h, omega, Kv, Kz0, method="exact"))
    assert np.all(np.isfinite(ode))
    # the default tolerance is 1e-12; the grid's corners (Kv = 2, Kz = 50, h~ = 100,
    # C nu = 0.9) reach 2e-12
    np.testing.assert_allclose(ode, exact, rtol=1e-11, atol=0)


@pytest.mark.parametrize("sensitivities,straight", [(False, True), (False, False), (True, False)])
def test_written_out_dopri8_step_is_diffrax_dopri8(sensitivities, straight):
    # jaxpen's Dormand-Prince 8(7) writes diffrax's stages out (straight-line, or a
    # scan over a stage buffer): one step must be diffrax's own.
    import diffrax

    from jaxpen._physics import solve as _solve

    rhs = _solve._with_sensitivities(_solve._rhs_constant) if sensitivities else _solve._rhs_constant
    term = diffrax.ODETerm(rhs)
    y0 = jnp.array([[0.1, 0.3, 0.0, 0.0], [1.7, 1.0, -0.2, 0.0]]) if sensitivities else jnp.array([0.1, 1.7])
    p, t0, t1 = jnp.array([0.39, 7.2]), 0.05, 0.21
    ref = diffrax.Dopri8()
    want = ref.step(term, t0, t1, y0, p, ref.init(term, t0, t1, y0, p), False)
    got = _solve._dopri8(straight).step(term, t0, t1, y0, p, None, False)
    np.testing.assert_allclose(got[0], want[0], rtol=1e-14, atol=1e-15)  # y1
    # the error estimate (~1e-9 here) is a difference of O(1) stage sums: rounding ~1e-16
    np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-15)


@pytest.mark.slow  # two solves of their own; tests/test_contract.py checks the derivatives' values
def test_depth_with_derivatives_is_the_plain_depth():
    # the plain solve runs the straight-line stages, the one with sensitivities the
    # scanned ones; the steps are chosen on y alone, so the depths agree to rounding
    u0, Kz = jnp.array([0.0, 0.02, 2.0, 40.0, 200.0]), jnp.array([0.5, 4.0, 7.2, 20.0, 50.0])
    plain = jax.vmap(lambda u, k: jaxpen.model.ode_depth_tilde(u, 0.39, k)[0])(u0, Kz)
    with_jvp, _ = jax.vmap(lambda u, k: jax.jvp(lambda a: jaxpen.model.ode_depth_tilde(a, 0.39, k)[0], (u,),
                                                (1.0,)))(u0, Kz)
    np.testing.assert_allclose(with_jvp, plain, rtol=1e-14, atol=0)


@pytest.mark.slow  # a solve compiled for each step budget
def test_step_count_is_the_budget_the_solve_needs():
    u0, Kv, Kz = 2 * 1.3, 0.39, 7.2
    steps, ok = jaxpen.model.ode_steps_tilde(u0, Kv, Kz)
    n = int(steps)
    assert bool(ok) and 5 <= n <= 40
    tol = jaxpen.model.Tolerances()
    for budget, found in ((n, True), (n - 1, False)):
        depth, _, ok = jaxpen.model.ode_depth_tilde(u0, Kv, Kz, tol=tol._replace(max_steps=budget))
        assert bool(ok) is found
    assert int(jaxpen.model.ode_steps_tilde(u0, Kv, Kz, tol=tol._replace(rtol=1e-8, atol=1e-8))[0]) < n


def test_ode_matches_scipy_solve_ivp():
    Kv, Kz0, ht, nu, h, omega = (a[::7] for a in GRID)
    out = jaxpen.penetration(D, RHO, RHO_G, PHI, h, omega, Kv=Kv, Kz0=Kz0, C=C)
    L = float(out.L[0])
    T = np.sqrt(L / 9.81)
    for i in range(len(Kv)):
        z, t = scipy_depth_tilde(2 * ht[i], Kv[i], Kz0[i] * (1 - C * nu[i]))
        assert abs(float(out.depth_tilde[i]) / z - 1) < 1e-7
        assert abs(float(out.depth[i]) / (L * z) - 1) < 1e-7
        assert abs(float(out.t_stop[i]) / (T * t) - 1) < 1e-7


def test_trajectory_ends_at_the_stop_and_matches_scipy():
    from scipy.integrate import solve_ivp

    u0, Kv, Kz = 3.0, 0.39, 7.2
    ts, z, v, ok = jaxpen.model.ode_trajectory_tilde(u0, Kv, Kz, n=50)
    assert bool(ok)
    depth, t_stop, _ = jaxpen.model.ode_depth_tilde(u0, Kv, Kz)
    assert abs(float(z[-1]) / float(depth) - 1) < 1e-10 and abs(float(v[-1])) < 1e-8
    ref = solve_ivp(lambda t, y: [y[1], 1 - Kv * y[1] ** 2 - Kz * y[0]], (0, float(ts[-1])), [0.0, np.sqrt(u0)],
                    t_eval=np.asarray(ts), method="DOP853", rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(z, ref.y[0], atol=1e-8)
    np.testing.assert_allclose(v, ref.y[1], atol=1e-8)


# Drops for the gradient checks: (d, rho, h, omega) with rho_g, phi fixed.
GRAD_DROPS = [(0.02, 14920.0, 0.057, 6.0), (0.03, 7710.0, 0.391, 10.0), (0.08, 1150.0, 0.008, 3.0),
              (0.015, 7865.0, 0.01, 150.0)]
ARGS = ("Kv", "Kz0", "C", "h", "omega", "d", "rho")


def _depth_of(method, **tol):
    def f(Kv, Kz0, C_, h, omega, d, rho):
        return jaxpen.penetration_depth(d, rho, 2500.0, 0.6, h, omega, Kv=Kv, Kz0=Kz0, C=C_, method=method, **tol)
    return f


# A second check of the depth's derivatives (tests/test_contract.py keeps jacfwd and jacrev of every
# field against central differences): slow tier
@pytest.mark.slow
@pytest.mark.parametrize("drop", GRAD_DROPS)
def test_gradients_against_finite_differences_and_exact(drop):
    d, rho, h, omega = drop
    x = (0.39, 7.2, 0.08, h, omega, d, rho)
    argnums = tuple(range(len(x)))
    f_ode = _depth_of("ode")
    g_rev = np.array(jax.grad(f_ode, argnums=argnums)(*x))
    g_fwd = np.array(jax.jacfwd(f_ode, argnums=argnums)(*x))
    g_exact = np.array(jax.grad(_depth_of("exact"), argnums=argnums)(*x))
    # Central differences of the ODE solved at tight tolerance, float64.
    g_fd = central_differences(_depth_of("ode", rtol=1e-13, atol=1e-13), x)
    for name, a, b, tol in [("fd", g_rev, g_fd, 1e-6), ("exact", g_rev, g_exact, 1e-7), ("fwd", g_fwd, g_rev, 1e-12)]:
        rel = np.abs(a - b) / np.abs(b)
        assert np.all(rel < tol), (name, dict(zip(ARGS, rel)))


@pytest.mark.slow  # its own vmapped gradient program; tests/test_contract.py checks the laid sphere's slope fast
def test_no_nan_gradients_under_vmap_including_laid_sphere():
    h = jnp.array([0.0, 0.0, 1e-6, 0.2, 2.0])
    omega = jnp.array([0.0, 0.0, 0.0, 5.0, 10.0])

    def f(h, omega, Kv, Kz0, C_):
        return jaxpen.penetration_depth(0.03, 7710.0, 2500.0, 0.6, h, omega, Kv=Kv, Kz0=Kz0, C=C_)

    g = jax.vmap(jax.grad(f, argnums=(0, 1, 2, 3, 4)), in_axes=(0, 0, None, None, None))(h, omega, 0.39, 7.2, 0.08)
    assert all(bool(jnp.all(jnp.isfinite(x))) for x in g)
    # At h = 0 the depth's h-derivative is the closed form's (finite, nonzero).
    ge = jax.grad(lambda h: jaxpen.penetration_depth(0.03, 7710.0, 2500.0, 0.6, h, 0.0, Kv=0.39, Kz0=7.2, C=0.08,
                                                     method="exact"))(0.0)
    assert abs(float(g[0][0]) / float(ge) - 1) < 1e-7


@pytest.mark.slow  # a consistency check of the batch paths; the fast tier keeps their oracles
def test_vmap_equals_python_loop_and_batch():
    h = np.array([0.01, 0.1, 0.5, 1.5])
    omega = np.array([0.0, 3.0, 6.0, 9.0])
    one = jax.jit(lambda h, w: jaxpen.penetration_depth(0.025, 8160.0, 2500.0, 0.6, h, w, Kv=0.39, Kz0=7.2, C=0.08))
    loop = np.array([float(one(a, b)) for a, b in zip(h, omega)])
    vm = np.asarray(jax.vmap(one)(h, omega))
    batch = np.asarray(jaxpen.penetration_depth(0.025, 8160.0, 2500.0, 0.6, h, omega, Kv=0.39, Kz0=7.2, C=0.08))
    np.testing.assert_allclose(vm, loop, rtol=1e-13)
    np.testing.assert_allclose(batch, loop, rtol=1e-13)


def test_broadcasting_shapes():
    h = np.linspace(0.01, 0.5, 3)[:, None]
    omega = np.array([0.0, 5.0])[None, :]
    out = jaxpen.penetration_depth(0.025, 8160.0, 2500.0, 0.6, h, omega, Kv=0.39, Kz0=7.2, C=0.08)
    assert out.shape == (3, 2)
    assert float(out[1, 1]) > float(out[1, 0])  # spin deepens


def test_second_call_with_same_shapes_does_not_retrace():
    from jaxpen._si import api as _api

    h = np.linspace(0.01, 0.5, 6)
    kw = dict(Kv=0.39, Kz0=7.2, C=0.08)
    jaxpen.penetration_depth(0.025, 8160.0, 2500.0, 0.6, h, 1.0, **kw)
    n = _api._evaluate._cache_size()
    jaxpen.penetration_depth(0.03, 7000.0, 2400.0, 0.58, h * 2, 2.0, Kv=0.5, Kz0=8.0, C=0.05)
    assert _api._evaluate._cache_size() == n


def test_paper_power_law_of_the_model():
    # Each sphere's drop-height range from Fig. 2's caption, log-spaced (the fit is log-log).
    spheres = [(0.020, 14920.0, 0.055, 0.412), (0.025, 8160.0, 0.0545, 0.400),
               (0.030, 7710.0, 0.002, 0.391), (0.080, 1150.0, 0.003, 2.170)]
    d, rho, h = (np.concatenate(c) for c in zip(*[
        (np.full(20, dd), np.full(20, rr), np.geomspace(lo, hi, 20)) for dd, rr, lo, hi in spheres]))
    out = jaxpen.penetration(d, rho, 2500.0, 0.6, h, 0.0, Kv=0.39, Kz0=7.2, C=0.0)
    dt = np.asarray(out.depth_tilde)
    H0 = h / np.asarray(out.L) + dt
    alpha, logA = np.polyfit(np.log(H0), np.log(dt), 1)
    assert abs(np.exp(logA) - 0.49) <= 0.01 and abs(alpha - 0.40) <= 0.01
