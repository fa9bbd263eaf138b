"""The fit of `jaxpen fit` for the shipped data, as one writes it today without jaxpen:
numpy, scipy and matplotlib only (the baseline of bench_time.py's "jaxpen fit vs a
scipy script" rows).

Run:  python benchmarks/scipy_fit_script.py [CSV] [--out DIR]
      (CSV default: the shipped jaxpen/spinning_sphere_reconstructed.csv)

Model (Carvalho et al., Eq. 3 made dimensionless): z'' = 1 - Kv z'^2 - Kz z from
z = 0, z'(0)^2 = 2 h / L, L = pi rho d / (6 rho_g phi); the depth is L z at the
first down-crossing of z' = 0. Linear spin law Kz(nu) = Kz0 (1 - C nu), nu =
|omega| d / sqrt(2 g h). Parameters: Kv and Kz0 per group (groups sorted), C shared,
Kv[dem] held at 0.68 (the DEM calibration the paper quotes), as `jaxpen fit` does for
this file. Objective "depths": one residual per drop, (log delta_model - log delta)
/ (sigma / delta). Searched in theta = (log Kv, log Kz0, logit of C on (0, 1/nu_max)),
from Kv = 1, Kz0 = 10, C = 1 / (2 nu_max), by scipy.optimize.least_squares (method
"lm", forward-difference Jacobian); every depth is solve_ivp DOP853 (rtol 1e-10,
atol 1e-12) with a terminal event on z' = 0. Writes DIR/delta_ratio.png:
delta/delta0 against nu, data and fit, per configuration with omega = 0 rows.
Prints the fitted values ("name = value" lines).
"""

import argparse
import csv
import math
import os
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares
from scipy.special import expit

FIXED = {"Kv[dem]": 0.68}
RTOL, ATOL = 1e-10, 1e-12
HERE = Path(__file__).resolve().parent
CSV = HERE.parent / "jaxpen" / "spinning_sphere_reconstructed.csv"


def read(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    cols = {k: np.array([float(r[k]) for r in rows]) for k in ("d", "rho", "rho_g", "phi", "h", "omega", "delta")}
    cols["sigma"] = np.array([float(r["sigma"]) for r in rows]) if "sigma" in rows[0] else None
    cols["g"] = np.array([float(r["g"]) for r in rows]) if "g" in rows[0] else np.full(len(rows), 9.81)
    cols["group"] = np.array([r.get("group", "all") for r in rows])
    return cols


def rhs(t, y, Kv, Kz):
    return [y[1], 1.0 - Kv * y[1] ** 2 - Kz * y[0]]


def stop(t, y, Kv, Kz):
    return y[1]


stop.terminal, stop.direction = True, -1


def depth_tilde(u0, Kv, Kz):
    """z at the first down-crossing of z' = 0; from rest (u0 = 0) start a hair after
    t = 0 on z = t^2 / 2 so that the event does not fire at once."""
    t0 = 0.0 if u0 > 0 else 1e-9
    y0 = [0.0, math.sqrt(u0)] if u0 > 0 else [t0 ** 2 / 2, t0]
    t1 = 2 * math.pi / math.sqrt(Kz) + 4 * math.sqrt(Kv) / Kz + 1.0
    sol = solve_ivp(rhs, (t0, t1), y0, method="DOP853", rtol=RTOL, atol=ATOL, events=stop, args=(Kv, Kz))
    if sol.status != 1:
        raise RuntimeError(f"no stop: {sol.message}")
    return sol.y_events[0][0, 0]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("csv", nargs="?", default=str(CSV))
    ap.add_argument("--out", default="out_scipy")
    a = ap.parse_args()

    c = read(a.csv)
    n = c["d"].size
    groups = sorted(set(c["group"].tolist()))
    G = len(groups)
    names = [f"Kv[{g}]" for g in groups] + [f"Kz0[{g}]" for g in groups] + ["C"]
    gi = np.array([groups.index(g) for g in c["group"]])
    L = np.pi * c["rho"] * c["d"] / (6 * c["rho_g"] * c["phi"])
    u0 = 2 * c["h"] / L
    pos = c["h"] > 0
    nu = np.where(pos, np.abs(c["omega"]) * c["d"] / np.sqrt(2 * c["g"] * np.where(pos, c["h"], 1.0)), 0.0)
    hi = 1.0 / nu.max()  # C nu < 1 for every drop
    weight = c["delta"] / c["sigma"] if c["sigma"] is not None else np.ones(n)
    log_meas = np.log(c["delta"])

    def natural(theta):
        return np.concatenate([np.exp(theta[:-1]), [hi * expit(theta[-1])]])

    def log_depths(v):
        kv, kz0, C = v[:G][gi], v[G:2 * G][gi], v[-1]
        kz = kz0 * (1 - C * nu)
        memo = {}  # identical drops solved once
        out = np.empty(n)
        for i in range(n):
            key = (u0[i], kv[i], kz[i])
            if key not in memo:
                memo[key] = math.log(L[i] * depth_tilde(*key))
            out[i] = memo[key]
        return out

    start = {nm: 1.0 if nm.startswith("Kv[") else 10.0 for nm in names[:-1]} | {"C": hi / 2} | FIXED
    theta0 = np.array([math.log(start[nm]) for nm in names[:-1]] + [0.0])  # logit(1/2) = 0
    free = np.array([nm not in FIXED for nm in names])

    def residuals(x):
        th = theta0.copy()
        th[free] = x
        return (log_depths(natural(th)) - log_meas) * weight

    res = least_squares(residuals, theta0[free], method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-10)
    th = theta0.copy()
    th[free] = res.x
    values = natural(th)
    for nm, v in zip(names, values):
        print(f"{nm} = {v:.10g}" + ("  (fixed)" if nm in FIXED else ""))
    print(f"loss = {float(res.fun @ res.fun):.10g}  (nfev {res.nfev}, status {res.status})")

    # figure: delta / delta0 against nu, for the configurations with omega = 0 drops
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    model = np.exp(log_depths(values))
    keys = [tuple(f"{c[k][i]:.11e}" for k in ("d", "rho", "rho_g", "phi", "h")) + (c["group"][i],) for i in range(n)]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for k in dict.fromkeys(keys):
        rows = np.array([kk == k for kk in keys])
        ref, spin = rows & (c["omega"] == 0), rows & (c["omega"] != 0)
        if not (ref.any() and spin.any()):
            continue
        d0, m0 = np.exp(log_meas[ref].mean()), model[ref][0]
        idx = np.flatnonzero(rows)[np.argsort(nu[rows])]
        line, = ax.plot(nu[idx], model[idx] / m0, "-")
        ax.plot(nu[spin], c["delta"][spin] / d0, "o", color=line.get_color(), ms=4,
                label=f"{k[-1]} d={float(k[0]) * 1e3:g} mm h={float(k[4]) * 1e3:g} mm")
    ax.set_xlabel(r"$\nu = \omega d / \sqrt{2 g h}$")
    ax.set_ylabel(r"$\delta / \delta_0$")
    ax.legend(fontsize=7)
    os.makedirs(a.out, exist_ok=True)
    fig.savefig(Path(a.out) / "delta_ratio.png", dpi=150, bbox_inches="tight")
    print(f"wrote {Path(a.out) / 'delta_ratio.png'}")


if __name__ == "__main__":
    main()
