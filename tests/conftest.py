import numpy as np
import pytest
from scipy.integrate import solve_ivp

# A reference bed and sphere; tests set h and omega to reach chosen h~ and nu.
D, RHO, RHO_G, PHI, G = 0.02, 8000.0, 2500.0, 0.6, 9.81
L_REF = np.pi * RHO * D / (6 * RHO_G * PHI)


def si_from_tilde(h_tilde, nu):
    """SI (h, omega) of the reference sphere for dimensionless h~ and nu."""
    h = np.asarray(h_tilde, float) * L_REF
    v_i = np.sqrt(2 * G * h)
    return h, np.asarray(nu, float) * v_i / D


def scipy_depth_tilde(u0, Kv, Kz, rtol=1e-12, atol=1e-14):
    """Independent oracle: scipy's DOP853 with a terminal event on v = 0."""

    def rhs(t, y):
        return [y[1], 1.0 - Kv * y[1] ** 2 - Kz * y[0]]

    def stop(t, y):
        return y[1]

    stop.terminal, stop.direction = True, -1
    # Start a hair after t = 0 when v(0) = 0 so the event is not hit at once:
    # first-order Taylor step z = t^2/2, v = t.
    t0 = 0.0 if u0 > 0 else 1e-9
    y0 = [0.0, np.sqrt(u0)] if u0 > 0 else [t0**2 / 2, t0]
    sol = solve_ivp(rhs, (t0, 100.0), y0, method="DOP853", rtol=rtol, atol=atol, events=stop)
    assert sol.status == 1, sol.message
    return sol.y_events[0][0, 0], sol.t_events[0][0]


@pytest.fixture(scope="session")
def kw():
    return dict(Kv=0.39, Kz0=7.2, C=0.08)
