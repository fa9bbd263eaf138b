"""`jaxpen.trajectory` against independent oracles: scipy's solve_ivp (DOP853,
rtol 1e-12, a terminal event at v = 0) on Katsuragi and Durian's force law in SI
units, the free fall before the contact, the Lambert-W depth, central finite
differences; its broadcasting, jit and vmap, and its input checks.

The bar of 1e-9 relative to the depth is the issue's: both solvers run at rtol
1e-12 on a state of order 1, so that their global errors over the few tens of
steps of a drop, and the dense interpolant's between the steps, stay far inside it
(measured: 5e-12 in z, 2e-13 in the stop time)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import PHI, RHO, RHO_G, D, G
from scipy.integrate import solve_ivp

import jaxpen

PATH_TOL = 1e-9  # the bar: |z - z_scipy| / delta over the whole path
H = np.array([0.05, 0.3, 1.2])  # m: h~ = h / L from 0.7 to 16
OMEGA = np.array([0.0, 40.0, 120.0])  # rad/s: nu from 0 to 1.2
KW = dict(Kv=0.39, Kz0=7.2)
LAWS = {
    "linear": (dict(C=0.08), lambda nu: 0.08 * nu),
    "saturating": (dict(C=0.9, chi_max=0.5), lambda nu: 0.5 * (1 - np.exp(-0.9 * nu / 0.5))),
}
N_T = 64  # times per drop


def katsuragi_durian(h, omega, chi, Kv=KW["Kv"], Kz0=KW["Kz0"], d=D, rho=RHO, rho_g=RHO_G, phi=PHI, g=G):
    """scipy's DOP853 (rtol 1e-12) on a = g - v^2 / d1 - (k / m) z from z = 0,
    v = v_i, terminal at v = 0. Returns (dense solution, t_stop, delta, v_i, d1, k / m)."""
    v_i = np.sqrt(2 * g * h)
    nu = omega * d / v_i
    d1 = np.pi / 6 * rho / (rho_g * phi) * d / Kv
    k_over_m = Kz0 * (1 - chi(nu)) * rho_g * phi * g * d**2 / (rho * np.pi * d**3 / 6)

    def stop(t, y):
        return y[1]

    stop.terminal, stop.direction = True, -1
    sol = solve_ivp(lambda t, y: [y[1], g - y[1] ** 2 / d1 - k_over_m * y[0]], (0, 10.0), [0.0, v_i],
                    method="DOP853", rtol=1e-12, atol=1e-15, events=stop, dense_output=True)
    assert sol.status == 1, sol.message
    return sol.sol, sol.t_events[0][0], sol.y_events[0][0, 0], v_i, d1, k_over_m


def times_for(t_stop, v_i):
    """N_T times of one drop, from before its release (at -v_i / g) to past its stop."""
    return np.concatenate([np.linspace(-1.5 * v_i / G, -1e-6, 8), [0.0], np.linspace(1e-6, 1.4 * t_stop, N_T - 9)])


@pytest.fixture(scope="module", params=list(LAWS))
def run(request):
    """The three drops of H, OMEGA under a law, each at its own N_T times (one call:
    drops (3, 1), times (3, N_T)), and scipy's solution of each."""
    params, chi = LAWS[request.param]
    refs = [katsuragi_durian(h, w, chi) for h, w in zip(H, OMEGA)]
    t = np.stack([times_for(r[1], r[3]) for r in refs])
    out = jaxpen.trajectory(D, RHO, RHO_G, PHI, H[:, None], OMEGA[:, None], t, spin_law=request.param, **KW,
                            **params)
    return out, t, refs


def test_matches_scipy_in_the_bed(run):
    out, t, refs = run
    assert out.z.shape == t.shape and out.t_stop.shape == t.shape
    z, v, a = (np.asarray(x) for x in (out.z, out.v, out.a))
    for i, (sol, t_stop, delta, v_i, d1, k_over_m) in enumerate(refs):
        bed = (t[i] >= 0) & (t[i] < t_stop)
        zr, vr = sol(t[i, bed])
        assert np.max(np.abs(z[i, bed] - zr)) / delta < PATH_TOL
        assert np.max(np.abs(v[i, bed] - vr)) / v_i < PATH_TOL
        # the acceleration: the force law at scipy's state, relative to g
        assert np.max(np.abs(a[i, bed] - (G - vr**2 / d1 - k_over_m * zr))) / G < PATH_TOL


def test_stop_time_and_depth_match_scipy_event(run):
    out, _, refs = run
    for i, (_, t_stop, delta, *_) in enumerate(refs):
        assert np.all(np.asarray(out.t_stop[i]) == float(out.t_stop[i, 0]))  # the drop's, broadcast over t
        assert abs(float(out.t_stop[i, 0]) - t_stop) / t_stop < PATH_TOL
        assert abs(float(out.delta[i, 0]) - delta) / delta < PATH_TOL


def test_at_rest_after_the_stop(run):
    out, t, _ = run
    after = t >= np.asarray(out.t_stop)
    assert after.sum(axis=1).min() > 5
    assert np.all(np.asarray(out.z)[after] == np.asarray(out.delta)[after])
    assert np.all(np.asarray(out.v)[after] == 0) and np.all(np.asarray(out.a)[after] == 0)


def test_free_fall_before_the_contact(run):
    out, t, refs = run
    for i, (_, _, _, v_i, _, _) in enumerate(refs):
        fall = t[i] < 0
        since = np.maximum(t[i, fall] + v_i / G, 0.0)  # time since the release; held before it
        np.testing.assert_allclose(out.z[i, fall], -H[i] + G * since**2 / 2, rtol=0, atol=1e-15 * H[i] * 10)
        np.testing.assert_allclose(out.v[i, fall], G * since, rtol=0, atol=1e-14 * v_i)
        np.testing.assert_array_equal(out.a[i, fall], np.where(since > 0, G, 0.0))


def test_acceleration_jumps_at_the_contact(run):
    out, t, refs = run
    for i, (_, _, _, v_i, d1, _) in enumerate(refs):
        j = int(np.flatnonzero(t[i] == 0)[0])
        assert float(out.a[i, j - 1]) == G  # free fall just before
        # a(0+) = g - v_i^2 / d1 (Katsuragi and Durian), to rounding
        assert abs(float(out.a[i, j]) - (G - v_i**2 / d1)) < 1e-12 * v_i**2 / d1
        assert float(out.z[i, j]) == 0 and abs(float(out.v[i, j]) - v_i) < 1e-14 * v_i


def test_depth_is_the_lambert_w_closed_form():
    # constant Kz (constant spin, any law): delta~ of Eq. 3 in closed form
    params, chi = LAWS["linear"]
    out = jaxpen.trajectory(D, RHO, RHO_G, PHI, H[:, None], OMEGA[:, None], np.zeros((3, N_T)), **KW, **params)
    L = np.pi * RHO * D / (6 * RHO_G * PHI)
    nu = OMEGA * D / np.sqrt(2 * G * H)
    exact = L * np.asarray(jaxpen.model.exact_depth_tilde(2 * H / L, KW["Kv"], KW["Kz0"] * (1 - chi(nu))))
    np.testing.assert_allclose(np.asarray(out.delta)[:, 0], exact, rtol=PATH_TOL)


def test_spin_decay_matches_scipy_through_the_spin_stop():
    # the spin falls at d omega/dt = -tau g / d and stops at t_spin = omega d / (tau g),
    # half-way down; scipy integrates the two smooth pieces on their own
    h, omega, tau, C = 0.3, 120.0, 16.0, 0.08
    v_i = np.sqrt(2 * G * h)
    d1 = np.pi / 6 * RHO / (RHO_G * PHI) * D / KW["Kv"]
    k0 = KW["Kz0"] * RHO_G * PHI * G * D**2 / (RHO * np.pi * D**3 / 6)
    t_spin = omega * D / (tau * G)

    def rhs(t, y):
        nu = max(omega - tau * G / D * t, 0.0) * D / v_i
        return [y[1], G - y[1] ** 2 / d1 - k0 * (1 - C * nu) * y[0]]

    def stop(t, y):
        return y[1]

    stop.terminal, stop.direction = True, -1
    opts = dict(method="DOP853", rtol=1e-12, atol=1e-15, dense_output=True)
    first = solve_ivp(rhs, (0, t_spin), [0.0, v_i], events=stop, **opts)
    assert first.status == 0  # still moving when the spin stops
    second = solve_ivp(rhs, (t_spin, 10.0), first.y[:, -1], events=stop, **opts)
    t_stop, delta = second.t_events[0][0], second.y_events[0][0, 0]
    t = np.linspace(0, 0.999 * t_stop, N_T)
    out = jaxpen.trajectory(D, RHO, RHO_G, PHI, h, omega, t, **KW, C=C, tau=tau)
    zr = np.where(t < t_spin, first.sol(np.minimum(t, t_spin))[0], second.sol(np.maximum(t, t_spin))[0])
    assert np.max(np.abs(np.asarray(out.z) - zr)) / delta < PATH_TOL
    assert abs(float(out.t_stop[0]) - t_stop) / t_stop < PATH_TOL
    assert abs(float(out.delta[0]) - delta) / delta < PATH_TOL


# ---- derivatives: reverse mode against central differences

THETA = np.array([KW["Kv"], KW["Kz0"], 0.08, 0.3, D, 40.0, RHO])  # Kv, Kz0, C, h, d, omega, rho
T_STOP = katsuragi_durian(0.3, 40.0, LAWS["linear"][1])[1]
V_I = np.sqrt(2 * G * 0.3)
# before the contact, early and late in the bed, past the stop
T_PROBE = np.array([-0.5 * V_I / G, 0.2 * T_STOP, 0.7 * T_STOP, 1.5 * T_STOP])


def _outputs(theta, t):
    Kv, Kz0, C, h, d, omega, rho = theta
    r = jaxpen.trajectory(d, rho, RHO_G, PHI, h, omega, t, Kv=Kv, Kz0=Kz0, C=C)
    return jnp.concatenate([r.z, r.v, r.a, r.t_stop[:1], r.delta[:1]])


@pytest.fixture(scope="module")
def jacobian():
    """d (z, v, a at T_PROBE, t_stop, delta) / d (THETA, t), by reverse mode."""
    return [np.asarray(j) for j in jax.jacrev(_outputs, argnums=(0, 1))(jnp.asarray(THETA), jnp.asarray(T_PROBE))]


@pytest.mark.slow  # its shifted points compile a batch of their own; the fast tier keeps the time derivatives
def test_derivatives_in_every_input_match_central_differences(jacobian):
    # Step 1e-5 relative: the truncation error (1e-10 relative) and the solver's
    # (1e-12 over a step of 1e-5, 1e-7) are both inside the 1e-6 asked.
    f = jax.jit(jax.vmap(_outputs, in_axes=(0, None)))  # one compile for the shifted points
    steps = 1e-5 * np.abs(THETA)
    shifted = np.concatenate([THETA + np.diag(steps), THETA - np.diag(steps)])
    y = np.asarray(f(jnp.asarray(shifted), jnp.asarray(T_PROBE)))
    fd = ((y[:len(THETA)] - y[len(THETA):]) / (2 * steps[:, None])).T
    scale = np.abs(fd).max(axis=0, keepdims=True) + 1e-300  # per input: the largest entry of its column
    assert np.all(np.abs(jacobian[0] - fd) <= 1e-6 * scale), np.abs(jacobian[0] - fd) / scale
    # past the stop: z = delta, so dz/dq = d delta/dq, and v, a are 0 with no derivative
    np.testing.assert_array_equal(jacobian[0][3], jacobian[0][-1])
    assert np.all(jacobian[0][[7, 11]] == 0)


def test_derivatives_in_time_are_the_velocity_and_the_acceleration(jacobian):
    values = np.asarray(_outputs(jnp.asarray(THETA), jnp.asarray(T_PROBE)))
    z, v, a = values[:4], values[4:8], values[8:12]
    dt = jacobian[1]
    np.testing.assert_allclose(np.diag(dt[:4]), v, rtol=1e-12, atol=1e-14)  # dz/dt = v
    np.testing.assert_allclose(np.diag(dt[4:8]), a, rtol=1e-12, atol=1e-14)  # dv/dt = a
    # da/dt, the jerk: central differences in t (away from the jumps)
    h = 1e-6 * T_STOP
    fa = jax.jit(lambda t: _outputs(jnp.asarray(THETA), t)[8:12])
    jerk = (np.asarray(fa(jnp.asarray(T_PROBE + h))) - np.asarray(fa(jnp.asarray(T_PROBE - h)))) / (2 * h)
    np.testing.assert_allclose(np.diag(dt[8:12]), jerk, rtol=1e-5, atol=1e-6 * np.abs(jerk).max())
    assert z[-1] == values[-1]


# ---- jit, vmap, broadcasting, checks


@pytest.fixture(scope="module")
def lanes():
    """jax.jit(jax.vmap) over h of one drop at its times, and the function."""
    f = jax.jit(jax.vmap(lambda h, t: jaxpen.trajectory(D, RHO, RHO_G, PHI, h, 40.0, t, **KW, C=0.08)))
    return f


def test_jit_and_vmap_give_the_broadcast_result(lanes):
    t = np.linspace(-0.01, 0.1, N_T)
    h = np.array([0.1, 0.3, 0.9])
    got = lanes(jnp.asarray(h), jnp.broadcast_to(jnp.asarray(t), (3, N_T)))
    want = jaxpen.trajectory(D, RHO, RHO_G, PHI, h[:, None], 40.0, t, **KW, C=0.08)
    for name in ("z", "v", "a", "t_stop", "delta"):
        np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=1e-13, atol=1e-15, err_msg=name)


def test_bad_input_under_jit_raises_naming_it(lanes):
    t = jnp.broadcast_to(jnp.linspace(-0.01, 0.1, N_T), (3, N_T))
    with pytest.raises(Exception, match=r"trajectory: h \(drop height, m\) must be finite and >= 0"):
        jax.block_until_ready(lanes(jnp.array([0.1, -0.3, 0.9]), t))


def test_broadcasting_solves_each_drop_once_and_orders_the_entries():
    # times (2, 1) against drops (3,): entry (j, i) is drop i at time j
    t = np.array([[0.01], [0.03]])
    out = jaxpen.trajectory(D, RHO, RHO_G, PHI, H, OMEGA, t, **KW, C=0.08)
    assert out.z.shape == (2, 3)
    again = jaxpen.trajectory(D, RHO, RHO_G, PHI, H[::-1], OMEGA[::-1], t, **KW, C=0.08)
    np.testing.assert_array_equal(np.asarray(out.z)[:, ::-1], np.asarray(again.z))
    assert np.all(np.diff(np.asarray(out.z), axis=0) > 0)  # each drop deeper at the later time


@pytest.mark.parametrize("bad, msg", [
    (dict(h=-0.3), r"h \(drop height, m\) must be finite and >= 0 at index \(1, 0\)"),
    (dict(t=np.nan), r"t \(time after the contact, s\) must be finite at index \(1, 0\)"),
    (dict(C=20.0), r"chi\(nu\)\| < 1"),
    (dict(Kv=0.0), r"Kv must be finite and > 0"),
])
def test_bad_input_raises_naming_the_parameter_and_its_range(bad, msg):
    h = np.array([[0.1], [0.3], [0.9]])
    t = np.zeros((3, N_T))
    kw = dict(KW, C=0.08)
    if "h" in bad:
        h = h.copy()
        h[1, 0] = bad["h"]
    if "t" in bad:
        t = t.copy()
        t[1, 0] = bad["t"]
    kw.update({k: v for k, v in bad.items() if k in ("C", "Kv")})
    with pytest.raises(ValueError, match=msg):
        jaxpen.trajectory(D, RHO, RHO_G, PHI, h, 40.0, t, **kw)
    out = jaxpen.trajectory(D, RHO, RHO_G, PHI, h, 40.0, t, **kw, check=False)
    bad_entries = np.asarray(out.status) > 0
    assert bad_entries.any() and np.all(np.isnan(np.asarray(out.z)[bad_entries]))
    assert np.all(np.isfinite(np.asarray(out.z)[~bad_entries]))
    assert jaxpen.model.TRAJECTORY_MESSAGES[int(np.asarray(out.status)[bad_entries][0]) - 1] in str(
        pytest.raises(ValueError, jaxpen.trajectory, D, RHO, RHO_G, PHI, h, 40.0, t, **kw).value)


def test_refuses_an_empty_batch_and_a_wrong_law():
    with pytest.raises(ValueError, match="empty batch"):
        jaxpen.trajectory(D, RHO, RHO_G, PHI, 0.3, 0.0, np.zeros(0), **KW, C=0.08)
    with pytest.raises(TypeError, match="missing"):
        jaxpen.trajectory(D, RHO, RHO_G, PHI, 0.3, 0.0, 0.01, **KW)
    with pytest.raises(ValueError, match="unknown spin_law"):
        jaxpen.trajectory(D, RHO, RHO_G, PHI, 0.3, 0.0, 0.01, **KW, spin_law="cubic", C=0.1)
