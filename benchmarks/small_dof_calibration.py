"""Coverage of the 95 % Wald and profile intervals at n - k = 10.

One bed, 13 drops (6 heights at omega = 0, 7 spinning drops at 3 heights), the
linear law (Kv = 0.39, Kz0 = 7.2, C = 0.05), 2 % lognormal noise. Each of R
replicas is fitted twice: with the sigma column stated (the chi^2 threshold, errors
scaled up by the Birge ratio max(1, sqrt(chi^2 / dof)) and never down) and without
it (the noise estimated, the F(1, n - k) threshold). With stated sigmas the Birge
scaling widens an interval whenever the scatter exceeds the sigmas, so its Wald
coverage is a little above 0.95 (0.961 for a linear model at 10 degrees of
freedom); without them, value +- 1.96 s is a t_10 interval, whose coverage is
0.922, while the profile's F threshold is exact for a linear model (0.95).

Run:  python benchmarks/small_dof_calibration.py [--R 200] [--seed 0]
Writes benchmarks/results/small_dof_calibration.txt.
"""

import argparse
import os
import time

import numpy as np

import jaxpen

TRUTH = {"Kv[all]": 0.39, "Kz0[all]": 7.2, "C": 0.05}
NOISE = 0.02
D, RHO, RHO_G, PHI, G = 0.025, 8160.0, 2500.0, 0.6, 9.81
Z95 = 1.959963984540054


def design():
    h0 = np.geomspace(0.005, 0.5, 6)
    spins = [(0.005, [4.0, 8.0, 12.0]), (0.02, [8.0, 16.0]), (0.08, [10.0, 20.0])]
    h = np.r_[h0, [hh for hh, ws in spins for _ in ws]]
    omega = np.r_[np.zeros(6), [w for _, ws in spins for w in ws]]
    n = h.size
    return dict(d=np.full(n, D), rho=np.full(n, RHO), rho_g=np.full(n, RHO_G), phi=np.full(n, PHI), h=h, omega=omega)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--R", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    cols = design()
    n = cols["h"].size
    depth = np.asarray(jaxpen.penetration_depth(cols["d"], cols["rho"], cols["rho_g"], cols["phi"], cols["h"],
                                                cols["omega"], Kv=TRUTH["Kv[all]"], Kz0=TRUTH["Kz0[all]"],
                                                C=TRUTH["C"]))
    truth = np.array(list(TRUTH.values()))
    rng = np.random.default_rng(a.seed)
    out = {k: {"wald": [], "prof": [], "conv": 0} for k in ("sigma stated", "no sigma")}
    t0 = time.perf_counter()
    for _ in range(a.R):
        meas = depth * np.exp(NOISE * rng.standard_normal(n))
        for k, extra in (("sigma stated", {"sigma": NOISE * meas}), ("no sigma", {})):
            res = jaxpen.fit({**cols, "group": np.full(n, "all"), "delta": meas, **extra})
            if not res.converged:
                continue
            out[k]["conv"] += 1
            se = np.where(np.isfinite(res.stderr), res.stderr, np.inf)
            out[k]["wald"].append(np.abs(res.values - truth) <= Z95 * se)
            iv = res.conf_interval(["C"])["C"]
            out[k]["prof"].append(iv.low <= TRUTH["C"] <= iv.high)
    lines = [f"n - k = {n - len(TRUTH)} (linear law, {n} drops, {100 * NOISE:g} % noise), R = {a.R}, seed {a.seed}, "
             f"{time.perf_counter() - t0:.0f} s; 95 % coverage +- binomial s.e."]
    for k, o in out.items():
        w, p = np.array(o["wald"]), np.array(o["prof"], float)
        m = len(p)
        lines.append(f"{k}: {o['conv']}/{a.R} converged; Wald " + ", ".join(
            f"{nm} {c:.3f}+-{np.sqrt(c * (1 - c) / m):.3f}" for nm, c in zip(TRUTH, w.mean(axis=0)))
            + f"; profile C {p.mean():.3f}+-{np.sqrt(p.mean() * (1 - p.mean()) / m):.3f}")
    text = "\n".join(lines)
    print(text)
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "small_dof_calibration.txt")
    with open(path, "w") as f:
        f.write(text + "\n")


if __name__ == "__main__":
    main()
