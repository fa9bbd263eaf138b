"""Benchmark: the joint fit (jaxpen, forward-mode Jacobian through diffrax) against
scipy.optimize.least_squares over the same objective with solve_ivp depths, and the
wall time of the `jaxpen fit` command line, cold and warm.

Run:  python benchmarks/bench_fit.py [--scipy-method trf|lm] [--skip-cli]

The scipy objective reimplements `jaxpen._fit._residuals_natural` (same data, same
theta: log Kv, log Kz0 per group, C = hi * logistic(t) on (0, 1/nu_max), Kv[dem]
fixed at 0.68, same start). Every depth is DOP853 on z'' = 1 - Kv z'^2 - Kz z with a
terminal event on z' = 0 (down-crossing), rtol 1e-10, atol 1e-12 (diffrax runs Tsit5
at rtol = atol = 1e-10; benchmarks/bench_predict.py finds DOP853 1e-10/1e-12 at least
as accurate). Identical solves within one evaluation (a ratio row's omega = 0 depth
is its configuration's omega = 0 row) are computed once, which only favours scipy.
The Jacobian is scipy's default finite difference: method "lm" (default here, the
fastest that converges, so the hardest baseline) uses MINPACK's forward difference
("2-point", step sqrt(eps) |x|); --scipy-method trf uses "3-point" (step eps^(1/3) |x|).
All of lm/2-point, trf/2-point and trf/3-point converge to the same optimum (~1e-7).
"""

import argparse
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares
from scipy.special import expit

ROOT = Path(__file__).resolve().parent.parent
CSV = ROOT / "data" / "spinning_sphere_reconstructed.csv"
FIXED = {"Kv[dem]": 0.68}


def _rhs(t, y, Kv, Kz):
    return [y[1], 1.0 - Kv * y[1] ** 2 - Kz * y[0]]


def _stop(t, y, Kv, Kz):
    return y[1]


_stop.terminal, _stop.direction = True, -1


def depth_tilde(u0, Kv, Kz, rtol, atol):
    """z at the first down-crossing of z' = 0; from rest (u0 = 0) start a hair after
    t = 0 on the Taylor step z = t^2/2, z' = t so the event does not fire at once."""
    t0 = 0.0 if u0 > 0 else 1e-9
    y0 = [0.0, math.sqrt(u0)] if u0 > 0 else [t0 ** 2 / 2, t0]
    t1 = 2 * math.pi / math.sqrt(Kz) + 4 * math.sqrt(Kv) / Kz + 1.0  # as jaxpen's window
    sol = solve_ivp(_rhs, (t0, t1), y0, method="DOP853", rtol=rtol, atol=atol, events=_stop, args=(Kv, Kz))
    if sol.status != 1:
        raise RuntimeError(f"no stop: {sol.message}")
    return sol.y_events[0][0, 0]


class ScipyObjective:
    """Weighted residuals (N,) of the joint objective, as `_residuals_natural`."""

    def __init__(self, problem, theta0, free, rtol, atol):
        c, d = problem.ds.columns, problem.data
        self.G, self.theta0, self.free = len(problem.groups), theta0, free
        self.lo, self.hi = np.asarray(d.lo), np.asarray(d.hi)
        self.group = np.asarray(d.group)[: problem.ds.n]
        self.L = np.pi * c["rho"] * c["d"] / (6 * c["rho_g"] * c["phi"])
        self.u0 = 2 * c["h"] / self.L
        v_i = np.sqrt(2 * c["g"] * np.where(c["h"] > 0, c["h"], 1.0))
        self.nu = np.where(c["h"] > 0, c["omega"] * c["d"] / v_i, 0.0)  # as jaxpen._scaling.scale
        self.log_meas, self.log_ref = np.asarray(d.log_meas), np.asarray(d.log_ref)
        self.ratio, self.weight = np.asarray(d.is_ratio), np.asarray(d.weight)
        self.tol, self.nfev, self.solves = (rtol, atol), 0, 0

    def natural(self, theta_free):
        th = self.theta0.copy()
        th[self.free] = theta_free
        G = self.G
        spin = np.where(np.isfinite(self.hi), self.lo + (self.hi - self.lo) * expit(th[2 * G:]),
                        self.lo + np.exp(th[2 * G:]))
        return np.exp(th[:G]), np.exp(th[G:2 * G]), spin

    def __call__(self, theta_free):
        self.nfev += 1
        Kv, Kz0, (C,) = self.natural(theta_free)
        memo = {}

        def depth(i, Kv_, Kz_):
            key = (self.u0[i], Kv_, Kz_)
            if key not in memo:
                memo[key] = self.L[i] * depth_tilde(self.u0[i], Kv_, Kz_, *self.tol)
            return memo[key]

        g = self.group
        kv, kz0 = Kv[g], Kz0[g]
        lp = np.log([depth(i, kv[i], kz0[i] * (1 - abs(C * self.nu[i]))) for i in range(len(g))])
        lp0 = np.array([math.log(depth(i, kv[i], kz0[i])) if self.ratio[i] else 0.0 for i in range(len(g))])
        self.solves += len(memo)
        r = np.where(self.ratio, lp - lp0 - (self.log_meas - self.log_ref), lp - self.log_meas)
        return r * self.weight


def run_cli(out, cache, figures):
    exe = shutil.which("jaxpen")
    cmd = ([exe] if exe else [sys.executable, "-m", "jaxpen._cli"]) + ["fit", "--out", str(out)]
    env = dict(os.environ, JAXPEN_CACHE=str(cache))
    t = time.perf_counter()
    p = subprocess.run(cmd + ([] if figures else ["--no-figures"]), env=env, capture_output=True, text=True)
    el = time.perf_counter() - t
    if p.returncode != 0:
        raise RuntimeError(f"{cmd} failed ({p.returncode}):\n{p.stderr[-2000:]}")
    return el


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scipy-method", choices=["lm", "trf"], default="lm")
    ap.add_argument("--rtol", type=float, default=1e-10, help="solve_ivp rtol (atol = rtol / 100)")
    ap.add_argument("--skip-cli", action="store_true", help="skip the `jaxpen fit` command timings")
    a = ap.parse_args()

    import jaxpen  # noqa: F401  (float64 on)
    from jaxpen import _fit
    from jaxpen._data import load_csv

    ds = load_csv(CSV)
    problem = _fit.prepare(ds)
    print(f"data: {ds.n} drops, groups {problem.groups}, parameters {problem.names}, fixed {FIXED}")

    print("\n== jaxpen fit_joint ==")
    t = time.perf_counter()
    fit = _fit.fit_joint(problem, fixed=FIXED)
    t_first = time.perf_counter() - t
    warm = []
    for _ in range(3):
        t = time.perf_counter()
        fit = _fit.fit_joint(problem, fixed=FIXED)
        warm.append(time.perf_counter() - t)
    t_jax = min(warm)
    print(f"first fit (incl. compile): {t_first:7.2f} s  (compile ~ {t_first - t_jax:.2f} s)")
    print(f"fit after compiling:       {t_jax:7.3f} s  (best of 3: {', '.join(f'{w:.3f}' for w in warm)})")
    print(f"values {dict(zip(fit.names, np.round(fit.values, 8)))}")
    print(f"loss {fit.loss:.10g}, converged {fit.converged}, iterations {fit.iterations}")

    print(f"\n== scipy least_squares ({a.scipy_method}) + solve_ivp DOP853 rtol={a.rtol:.0e} atol={a.rtol / 100:.0e} ==")
    theta0, free = _fit._theta_start(problem, None, FIXED)
    obj = ScipyObjective(problem, theta0, free, a.rtol, a.rtol / 100)
    jac = "3-point" if a.scipy_method == "trf" else "2-point"  # lm: MINPACK's forward difference only
    t = time.perf_counter()
    res = least_squares(obj, theta0[free], method=a.scipy_method, jac=jac, xtol=1e-12, ftol=1e-12, gtol=1e-10)
    t_scipy = time.perf_counter() - t
    sv = np.concatenate(obj.natural(res.x))
    loss_s = float(res.fun @ res.fun)
    print(f"time {t_scipy:.2f} s | jac {jac} | nfev {obj.nfev} (residual vectors; least_squares reports "
          f"nfev={res.nfev}, njev={res.njev}) | {obj.solves} solve_ivp calls | status {res.status}: {res.message}")
    print(f"values {dict(zip(problem.names, np.round(sv, 8)))}")
    print(f"loss {loss_s:.10g}")

    rel = np.abs(sv / fit.values - 1)
    print("\n== agreement ==")
    for n, vj, vs, e in zip(problem.names, fit.values, sv, rel):
        print(f"  {n:16s} jaxpen {vj:.10g}  scipy {vs:.10g}  rel diff {e:.1e}")
    print(f"  loss             jaxpen {fit.loss:.10g}  scipy {loss_s:.10g}  rel diff {abs(loss_s / fit.loss - 1):.1e}")
    ratio = t_scipy / t_jax
    rows = [("scipy / jaxpen fit (warm)", f"{ratio:,.0f}x", ">= 50x", ratio >= 50),
            ("parameters agree", f"{rel.max():.1e}", "<= 1e-5 rel", rel.max() <= 1e-5)]
    print(f"\nratio scipy / jaxpen fit after compiling: {ratio:,.1f}x; jaxpen compile {t_first - t_jax:.2f} s")

    if not a.skip_cli:
        print("\n== `jaxpen fit --out <tmpdir>` wall time (subprocess) ==")
        with tempfile.TemporaryDirectory() as tmp:
            cache = Path(tmp) / "cache"
            cold = run_cli(Path(tmp) / "out_cold", cache, True)
            print(f"cold (empty JAXPEN_CACHE), figures: {cold:6.2f} s")
            hot = run_cli(Path(tmp) / "out_warm", cache, True)
            print(f"warm (same JAXPEN_CACHE),  figures: {hot:6.2f} s")
            nofig = run_cli(Path(tmp) / "out_nofig", cache, False)
            print(f"warm, --no-figures:                 {nofig:6.2f} s")
        rows += [("cli cold, figures", f"{cold:.1f} s", "< 20 s", cold < 20),
                 ("cli warm, figures", f"{hot:.1f} s", "< 5 s", hot < 5),
                 ("cli warm, --no-figures", f"{nofig:.1f} s", "< 5 s", nofig < 5)]

    print("\n== summary ==")
    for name, val, target, ok in rows:
        print(f"  {name:28s} {val:>10s}  target {target:12s} {'PASS' if ok else 'MISS'}")


if __name__ == "__main__":
    main()
