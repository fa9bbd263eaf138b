"""Hand-written numba DOPRI5 baseline for benchmarks; not part of the jaxpen package.

Per drop, integrates z'' = 1 - Kv z'^2 - Kz z, z(0) = 0, z'(0) = sqrt(u0) to the terminal
event z' = 0 and returns z there: Dormand-Prince 5(4) with FSAL, Hairer's PI step control
(safety 0.9), mixed rtol/atol RMS norm and initial step guess; the event time is a Newton
root of the cubic Hermite of v on the last step, z the quintic Hermite of z there (z'' is
known at both ends; a cubic's O(h^4) error would be 40-130x the tolerance). Drops run
in parallel over all cores (numba.prange).

Run:  pip install numba && python benchmarks/numba_dopri5.py
"""

import math
import timeit

import numba
import numpy as np

# Dormand-Prince 5(4) tableau (the system is autonomous, so the c_i are not needed)
A21, A31, A32 = 1 / 5, 3 / 40, 9 / 40
A41, A42, A43 = 44 / 45, -56 / 15, 32 / 9
A51, A52, A53, A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
A61, A62, A63, A64, A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
B1, B3, B4, B5, B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
E1, E3, E4, E5, E6, E7 = 71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40
SAFE, FACMIN, FACMAX, BETA, EXPO1 = 0.9, 0.2, 10.0, 0.04, 0.2 - 0.75 * 0.04  # PI control
jit = numba.njit(inline="always")


@jit
def _norm(ez, ev, z0, v0, z1, v1, rtol, atol):  # mixed rtol/atol RMS norm
    sz, sv = atol + rtol * max(abs(z0), abs(z1)), atol + rtol * max(abs(v0), abs(v1))
    return math.sqrt(0.5 * ((ez / sz) ** 2 + (ev / sv) ** 2))


@jit
def _hermite(th, y0, y1, f0, f1, h):  # cubic Hermite at step fraction th, and d/dth
    t2, t3 = th * th, th * th * th
    p = (2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + th) * h * f0 + (3 * t2 - 2 * t3) * y1
    dp = (6 * t2 - 6 * th) * (y0 - y1) + (3 * t2 - 4 * th + 1) * h * f0 + (3 * t2 - 2 * th) * h * f1
    return p + (t3 - t2) * h * f1, dp


@jit
def _quintic(th, z0, z1, v0, v1, a0, a1, h):  # quintic Hermite of z from z, z' = v, z'' = a at both ends
    t3 = th * th * th
    t4, t5 = t3 * th, t3 * th * th
    return ((1 - 10 * t3 + 15 * t4 - 6 * t5) * z0 + (10 * t3 - 15 * t4 + 6 * t5) * z1
            + h * ((th - 6 * t3 + 8 * t4 - 3 * t5) * v0 + (-4 * t3 + 7 * t4 - 3 * t5) * v1)
            + 0.5 * h * h * ((th * th - 3 * t3 + 3 * t4 - t5) * a0 + (t3 - 2 * t4 + t5) * a1))


@numba.njit
def _solve_one(u0, kv, kz, rtol, atol, max_steps):
    # at u0 = 0 start at t0 = 1e-9 (z = t0^2/2, v = t0) so the event is not hit at t = 0
    z, v = (0.0, math.sqrt(u0)) if u0 > 0.0 else (0.5e-18, 1e-9)
    a = 1.0 - kv * v * v - kz * z  # dz/dt = v, dv/dt = a
    d0, d1 = _norm(z, v, z, v, z, v, rtol, atol), _norm(v, a, z, v, z, v, rtol, atol)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1  # Hairer's initial step
    ze, ve = z + h0 * v, v + h0 * a
    d2 = _norm(ve - v, 1.0 - kv * ve * ve - kz * ze - a, z, v, z, v, rtol, atol) / h0
    dm = max(d1, d2)
    h = min(100.0 * h0, max(1e-6, h0 * 1e-3) if dm <= 1e-15 else (0.01 / dm) ** 0.2)
    facold, rejected = 1e-4, False
    for n in range(max_steps):  # stage k_i is (v_i, a_i); (v, a) is k1 by FSAL
        z2, v2 = z + h * A21 * v, v + h * A21 * a
        a2 = 1.0 - kv * v2 * v2 - kz * z2
        z3, v3 = z + h * (A31 * v + A32 * v2), v + h * (A31 * a + A32 * a2)
        a3 = 1.0 - kv * v3 * v3 - kz * z3
        z4 = z + h * (A41 * v + A42 * v2 + A43 * v3)
        v4 = v + h * (A41 * a + A42 * a2 + A43 * a3)
        a4 = 1.0 - kv * v4 * v4 - kz * z4
        z5 = z + h * (A51 * v + A52 * v2 + A53 * v3 + A54 * v4)
        v5 = v + h * (A51 * a + A52 * a2 + A53 * a3 + A54 * a4)
        a5 = 1.0 - kv * v5 * v5 - kz * z5
        z6 = z + h * (A61 * v + A62 * v2 + A63 * v3 + A64 * v4 + A65 * v5)
        v6 = v + h * (A61 * a + A62 * a2 + A63 * a3 + A64 * a4 + A65 * a5)
        a6 = 1.0 - kv * v6 * v6 - kz * z6
        zn = z + h * (B1 * v + B3 * v3 + B4 * v4 + B5 * v5 + B6 * v6)
        vn = v + h * (B1 * a + B3 * a3 + B4 * a4 + B5 * a5 + B6 * a6)
        an = 1.0 - kv * vn * vn - kz * zn  # k7 = k1 of the next step
        ez = h * (E1 * v + E3 * v3 + E4 * v4 + E5 * v5 + E6 * v6 + E7 * vn)
        ev = h * (E1 * a + E3 * a3 + E4 * a4 + E5 * a5 + E6 * a6 + E7 * an)
        err = _norm(ez, ev, z, v, zn, vn, rtol, atol)
        fac11 = err ** EXPO1
        if err > 1.0:  # reject and retry with a smaller step
            h /= min(1.0 / FACMIN, fac11 / SAFE)
            rejected = True
            continue
        if vn <= 0.0:  # event v = 0 in this step: safeguarded Newton on the Hermite of v
            lo, hi, th = 0.0, 1.0, v / (v - vn)
            for _ in range(60):  # Newton, bisecting whenever it leaves the bracket
                p, dp = _hermite(th, v, vn, a, an, h)
                lo, hi = (th, hi) if p > 0.0 else (lo, th)
                tn = th - p / dp if dp != 0.0 else -1.0
                tn = tn if lo <= tn <= hi else 0.5 * (lo + hi)
                th, dth = tn, tn - th
                if abs(dth) < 1e-15:
                    break
            # z from the quintic: the cubic's O(h^4) error would dominate the integrator's
            return _quintic(th, z, zn, v, vn, a, an, h), n + 1
        fac = max(1.0 / FACMAX, min(1.0 / FACMIN, fac11 / facold ** BETA / SAFE))
        h = min(h / fac, h) if rejected else h / fac
        z, v, a, facold, rejected = zn, vn, an, max(err, 1e-4), False
    return np.nan, max_steps


@numba.njit(parallel=True)
def _solve_many(u0, kv, kz, rtol, atol, max_steps):
    out, steps = np.empty(u0.shape[0]), np.empty(u0.shape[0], np.int64)
    for i in numba.prange(u0.shape[0]):
        out[i], steps[i] = _solve_one(u0[i], kv[i], kz[i], rtol, atol, max_steps)
    return out, steps


def depth_tilde(u0, Kv, Kz, rtol=1e-10, atol=1e-10, max_steps=100000, steps=False):
    """Dimensionless final depth per drop (equal-length arrays); NaN where max_steps
    is hit. steps=True: (depth, the steps tried per drop, accepted and rejected)."""
    u0, Kv, Kz = (np.ascontiguousarray(x, dtype=np.float64).ravel() for x in (u0, Kv, Kz))
    depth, n = _solve_many(u0, Kv, Kz, float(rtol), float(atol), int(max_steps))
    return (depth, n) if steps else depth


def warmup():
    """Compile the kernels (call once before timing)."""
    depth_tilde(np.array([1.0, 0.0]), np.array([0.5, 0.5]), np.array([10.0, 10.0]))


if __name__ == "__main__":
    from scipy.special import lambertw

    rng, n = np.random.default_rng(0), 10_000
    u0 = 2.0 * 10.0 ** rng.uniform(-2.0, 2.0, n)  # u0 = 2 h~, h~ log-uniform in [1e-2, 1e2]
    kv, kz = rng.uniform(0.2, 1.0, n), rng.uniform(3.0, 30.0, n)
    r = 2.0 * kv / kz
    xi = -(1.0 + r - r * kv * u0) * np.exp(-(1.0 + r))
    exact = 1.0 / kz + (1.0 + lambertw(xi, 0).real) / (2.0 * kv)
    warmup()
    print(f"numba {numba.__version__}, {numba.get_num_threads()} threads, {n} drops")
    print(f"{'rtol=atol':>9} {'us/drop':>8} {'max rel err':>12}")
    for tol in (1e-8, 1e-9, 1e-10, 1e-11):
        d = depth_tilde(u0, kv, kz, rtol=tol, atol=tol)
        best = min(timeit.repeat(lambda tol=tol: depth_tilde(u0, kv, kz, tol, tol), number=1, repeat=3))
        print(f"{tol:9.0e} {best / n * 1e6:8.3f} {np.max(np.abs(d / exact - 1.0)):12.2e}")
