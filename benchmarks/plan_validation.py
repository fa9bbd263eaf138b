"""Validation of `jaxpen.plan` by simulation.

Part 1, parameter errors (linear law, Kv = 0.39, Kz0 = 7.2, C = 0.08, 2 % lognormal
depth noise, n = 35 drops, no earlier data). Designs of the same size within the
same apparatus limits (the Fig. 4 spheres 20, 30 and 80 mm, h from 2 to 412 mm,
omega from 0 to 10 rad/s, bed rho_g = 2500, phi = 0.6):
    paper    the seven Fig. 4 configurations (sphere, h) of the shipped data, each
             with omega at 5 evenly spread values from 0 to 10 rad/s;
    random   sphere, h and omega uniform within the limits (seed 0);
    plan-D   jaxpen.plan, criterion DOptimal();
    plan-C   jaxpen.plan, criterion COptimal("C", keep=2).
Each is simulated R times, refitted with jaxpen.fit, and its RMS error compared with
the paper-like design's and with the stderr jaxpen.predicted_stderr gives.

Part 2, law discrimination: data from the saturating law (C = 0.08, chi_max = 0.5),
fitted with the linear and the saturating law; AIC(linear) - AIC(saturating) over
R_disc replicas, at growing n, for the planned (criterion TOptimal("linear")) and the
paper-like designs. Reports the smallest n at which the median difference exceeds 10.

    python benchmarks/plan_validation.py [--R 200] [--R-disc 30] [--out FILE]
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

import jaxpen

SPHERES = [(0.02, 14920.0), (0.03, 7710.0), (0.08, 1150.0)]
BED = (2500.0, 0.6)
H, OMEGA = (0.002, 0.412), (0.0, 10.0)
LIMITS = jaxpen.Limits(spheres=SPHERES, bed=BED, h=H, omega=OMEGA)
FIG4 = [(0.02, 14920.0, 0.057), (0.02, 14920.0, 0.412), (0.03, 7710.0, 0.002), (0.03, 7710.0, 0.045),
        (0.03, 7710.0, 0.391), (0.08, 1150.0, 0.003), (0.08, 1150.0, 0.008)]
NOISE = 0.02
LINEAR = {"Kv": 0.39, "Kz0": 7.2, "C": 0.08}
SATURATING = {"Kv": 0.39, "Kz0": 7.2, "C": 0.08, "chi_max": 0.5}
NAMES = {"Kv": "Kv[plan]", "Kz0": "Kz0[plan]"}


def columns(d, rho, h, omega):
    m = len(d)
    return {"group": ["plan"] * m, "d": np.asarray(d, float), "rho": np.asarray(rho, float),
            "rho_g": np.full(m, BED[0]), "phi": np.full(m, BED[1]), "h": np.asarray(h, float),
            "omega": np.asarray(omega, float)}


def paper_design(n):
    k = n // len(FIG4)
    rows = [(d, rho, h, w) for d, rho, h in FIG4 for w in np.linspace(*OMEGA, k)]
    return columns(*np.array(rows).T)


def random_design(n, seed=0):
    rng = np.random.default_rng(seed)
    s = rng.integers(len(SPHERES), size=n)
    return columns([SPHERES[i][0] for i in s], [SPHERES[i][1] for i in s], rng.uniform(*H, n), rng.uniform(*OMEGA, n))


def true_depths(cols, truth, law):
    spin = {k: v for k, v in truth.items() if k not in ("Kv", "Kz0")}
    return np.asarray(jaxpen.penetration_depth(cols["d"], cols["rho"], cols["rho_g"], cols["phi"], cols["h"],
                                               cols["omega"], Kv=truth["Kv"], Kz0=truth["Kz0"], spin_law=law, **spin))


def start_of(truth):
    return {NAMES.get(k, k): v for k, v in truth.items()}


def replicas(cols, truth, law, R, rng, laws):
    """Fits of R noisy replicas with each law of `laws`: {law: [FitResult]}."""
    depth = true_depths(cols, truth, law)
    out = {name: [] for name in laws}
    for _ in range(R):
        data = {**cols, "delta": depth * np.exp(NOISE * rng.standard_normal(depth.size))}
        for name in laws:
            start = {k: v for k, v in start_of(truth).items() if k in ("Kv[plan]", "Kz0[plan]", "C")}
            out[name].append(jaxpen.fit(data, spin_law=name, start=start))
    return out


def part1(R, rng):
    t0 = time.monotonic()
    designs = {
        "paper": paper_design(35),
        "random": random_design(35),
        "plan-D": jaxpen.plan(LINEAR, 35, LIMITS, noise=NOISE, criterion=jaxpen.DOptimal()).columns,
        "plan-C": jaxpen.plan(LINEAR, 35, LIMITS, noise=NOISE, criterion=jaxpen.COptimal("C", keep=2.0)).columns,
    }
    truth = start_of(LINEAR)
    rows = {}
    for name, cols in designs.items():
        predicted = jaxpen.predicted_stderr(LINEAR, cols, noise=NOISE)
        fits = replicas(cols, LINEAR, "linear", R, rng, ["linear"])["linear"]
        err = np.array([[f.value(p) - truth[p] for p in predicted] for f in fits])
        rms = np.sqrt(np.mean(err**2, axis=0))
        rows[name] = {"predicted_stderr": predicted, "rms_error": dict(zip(predicted, rms.tolist())),
                      "converged": int(sum(f.converged for f in fits)), "R": R}
        print(f"  {name:<7} " + "  ".join(f"{p} rms {r:.4g} (predicted {predicted[p]:.4g}, "
                                           f"ratio {predicted[p] / r:.3f})" for p, r in zip(predicted, rms)),
              flush=True)
    print(f"  ({time.monotonic() - t0:.0f} s)")
    return rows


def part2(R, rng, n_plan, n_paper):
    t0 = time.monotonic()
    out = {"plan": {}, "paper": {}}
    for kind, ns in (("plan", n_plan), ("paper", n_paper)):
        for n in ns:
            if kind == "plan":
                p = jaxpen.plan(SATURATING, n, LIMITS, spin_law="saturating", noise=NOISE,
                                criterion=jaxpen.TOptimal("linear"))
                cols, stat = p.columns, p.discrimination
            else:
                cols, stat = paper_design(n), None
            fits = replicas(cols, SATURATING, "saturating", R, rng, ["linear", "saturating"])
            d_aic = np.array([a.aic - b.aic for a, b in zip(fits["linear"], fits["saturating"])])
            out[kind][n] = {"median_dAIC": float(np.median(d_aic)), "mean_dAIC": float(d_aic.mean()),
                            "fraction_above_10": float(np.mean(d_aic > 10)), "expected_statistic": stat}
            print(f"  {kind:<6} n = {n:<4} median dAIC {np.median(d_aic):7.2f}, P(dAIC > 10) = "
                  f"{np.mean(d_aic > 10):.2f}" + (f", planned statistic {stat:.2f}" if stat else ""), flush=True)
    print(f"  ({time.monotonic() - t0:.0f} s)")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--R", type=int, default=200, help="replicas per design, part 1")
    ap.add_argument("--R-disc", type=int, default=30, help="replicas per design and n, part 2")
    ap.add_argument("--n-plan", default="28,42,56,70,84", help="sizes of the planned designs, part 2")
    ap.add_argument("--n-paper", default="280,560,840,1120", help="sizes of the paper-like designs (multiples of 7)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "plan_validation.json"))
    a = ap.parse_args(argv)
    rng = np.random.default_rng(1)
    print(f"part 1: RMS errors of {a.R} refitted replicas, n = 35, {100 * NOISE:g} % noise")
    p1 = part1(a.R, rng)
    paper = p1["paper"]["rms_error"]
    print("\ntargets (ratios of RMS errors to the paper-like design's):")
    checks = []
    for name, target, others in (("plan-C", {"C": 0.5}, 2.0), ("plan-D", None, 0.75)):
        ratio = {p: r / paper[p] for p, r in p1[name]["rms_error"].items()}
        for p, r in ratio.items():
            bound = target[p] if target and p in target else others
            checks.append((f"{name} {p} RMS / paper", r, bound, r <= bound))
    for name, row in p1.items():
        for p, pred in row["predicted_stderr"].items():
            dev = pred / row["rms_error"][p] - 1
            checks.append((f"{name} {p} predicted / replica RMS - 1", dev, 0.15, abs(dev) <= 0.15))
    for label, v, bound, ok in checks:
        print(f"  {label:<42} {v:7.3f}  (bound {bound:g})  {'met' if ok else 'MISSED'}")
    print(f"\npart 2: AIC(linear) - AIC(saturating), saturating data, {a.R_disc} replicas per n")
    p2 = part2(a.R_disc, rng, [int(v) for v in a.n_plan.split(",")], [int(v) for v in a.n_paper.split(",")])
    first = {k: next((n for n, r in v.items() if r["median_dAIC"] > 10), None) for k, v in p2.items()}
    print(f"  smallest n with median dAIC > 10: planned {first['plan']}, paper-like {first['paper']} "
          f"(none means beyond the sizes tried)")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps({"part1": p1, "checks": [list(c) for c in checks], "part2": p2,
                                       "first_n": first, "R": a.R, "R_disc": a.R_disc}, indent=1, default=str))
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
