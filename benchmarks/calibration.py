"""Calibration study of `jaxpen.fit`: are its standard errors honest?

A two-group design ("lab": the paper's experiments; "dem": its DEM runs) is built
from known parameters, R replicas get fresh 2 % lognormal noise on every depth, and
each replica is fitted with both objectives ("depths", the exact likelihood, and
"ratios", the paper's framing) and with an independent baseline: scipy
least_squares on every log depth with the closed-form (Lambert W) depth of
docs/physics.md. For each parameter it reports the coverage of the
+-1 and +-1.96 stderr intervals (68.27 % and 95 % nominal), the mean and sd of
z = (value - truth) / stderr, the RMS error and its ratio to the baseline's, and
marks the "depths" objective PASS/MISS against the targets below.

Run:  python benchmarks/calibration.py [--R 200] [--seed 0] [--quick] [--distributed]
--distributed splits the replicas over the processes of a multi-controller JAX run
(`jaxpen.model.map_replicas`; see docs/performance.md for a cluster); the numbers
are those of one process.
--quick runs R = 10 as a smoke check and does not overwrite the JSON; otherwise
the numbers go to benchmarks/results/calibration.json.
"""

import argparse
import json
import time
from pathlib import Path

import jax
import numpy as np
from scipy.optimize import least_squares
from scipy.special import expit, lambertw
from scipy.stats import t as student_t

import jaxpen

OUT = Path(__file__).resolve().parent / "results" / "calibration.json"
G_ACC = 9.81
NOISE = 0.02  # relative (lognormal) error of one depth
C_TRUE = 0.05
GROUPS = {  # truth and bed per group
    "lab": dict(Kv=0.39, Kz0=7.2, rho_g=2500.0, phi=0.6),
    "dem": dict(Kv=0.68, Kz0=26.84, rho_g=2600.0, phi=0.554),
}
Z68, Z95 = 1.0, 1.96
TARGETS = dict(cov95=(0.92, 0.98), sd_z=(0.85, 1.15), rms_ratio=1.05)


def design():
    """Columns (no delta) of the drops. Every group has several heights at omega = 0
    so that Kv and Kz0 are each determined; spins sit at the low heights, where nu is
    largest, with the omega = 0 rows of the same configuration as the ratios'
    references (one per lab configuration, two per DEM configuration)."""
    rows = []

    def add(group, d, rho, h, omegas):
        rows.extend((group, d, rho, h, w) for w in omegas)

    lab_h = np.geomspace(0.002, 0.4, 10)
    for d, rho in ((0.02, 14920.0), (0.025, 8160.0), (0.03, 7710.0)):
        for i, h in enumerate(lab_h):
            add("lab", d, rho, h, [0.0] + ([2.0, 4.0, 6.0, 8.0, 10.0] if i in (0, 2, 4) else []))
    for h in np.geomspace(0.005, 0.04, 5):
        add("dem", 0.015, 7865.0, h, [0.0, 0.0, 50.0, 100.0, 150.0, 200.0, 250.0, 300.0])
    group, d, rho, h, omega = (np.array(c) for c in zip(*rows))
    bed = {k: np.array([GROUPS[g][k] for g in group]) for k in ("rho_g", "phi")}
    return {"group": group.tolist(), "d": d, "rho": rho, **bed, "h": h, "omega": omega}


def nu_of(c):
    return c["omega"] * c["d"] / np.sqrt(2 * G_ACC * c["h"])


def closed_form_depth(c, Kv, Kz0, C):
    """The exact depth [m] of docs/physics.md (principal Lambert W branch), per drop arrays Kv, Kz0."""
    L = np.pi * c["rho"] * c["d"] / (6 * c["rho_g"] * c["phi"])
    Kz = Kz0 * (1 - C * nu_of(c))
    r = 2 * Kv / Kz
    u0 = 2 * c["h"] / L
    xi = -(1 + r - r * Kv * u0) * np.exp(-(1 + r))
    return L * (1 / Kz + (1 + lambertw(xi, 0).real) / (2 * Kv))


class Baseline:
    """scipy least_squares of every log depth, theta = (log Kv[G], log Kz0[G], logit C)
    with C mapped onto (0, 1/nu_max) as the linear law requires; started where
    jaxpen.fit starts (Kv = 1, Kz0 = 10, C mid-range)."""

    def __init__(self, c, groups):
        self.c, self.G = c, len(groups)
        self.gidx = np.array([groups.index(g) for g in c["group"]])
        self.c_max = 1 / nu_of(c).max()
        self.start = np.r_[np.zeros(self.G), np.full(self.G, np.log(10.0)), 0.0]

    def natural(self, x):
        return np.r_[np.exp(x[:2 * self.G]), self.c_max * expit(x[-1])]

    def log_depth(self, v):
        Kv, Kz0 = v[:self.G][self.gidx], v[self.G:2 * self.G][self.gidx]
        return np.log(closed_form_depth(self.c, Kv, Kz0, v[-1]))

    def fit(self, log_meas):
        res = least_squares(lambda x: (self.log_depth(self.natural(x)) - log_meas) / NOISE, self.start,
                            method="trf", jac="3-point", x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12)
        return self.natural(res.x), res.status > 0


def summarize(values, stderr, truth, rms_base):
    z = (values - truth) / stderr
    rms = np.sqrt(np.mean((values - truth) ** 2, axis=0))
    return {"cov68": np.mean(np.abs(z) <= Z68, axis=0), "cov95": np.mean(np.abs(z) <= Z95, axis=0),
            "mean_z": z.mean(axis=0), "sd_z": z.std(axis=0, ddof=1), "rms": rms, "rms_ratio": rms / rms_base}


def verdicts(s, j):
    lo, hi = TARGETS["cov95"]
    zlo, zhi = TARGETS["sd_z"]
    return {"cov95": bool(lo <= s["cov95"][j] <= hi), "sd_z": bool(zlo <= s["sd_z"][j] <= zhi),
            "rms_ratio": bool(s["rms_ratio"][j] <= TARGETS["rms_ratio"])}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--R", type=int, default=200, help="replicas")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="R = 10 smoke check; no JSON written")
    ap.add_argument("--distributed", nargs="?", const="auto", metavar="HOST:PORT,N,I",
                    help="split the replicas over the processes of a multi-controller JAX run: the cluster "
                         "(SLURM, Open MPI, ...) found from the environment, or process I of N with the "
                         "coordinator at HOST:PORT")
    a = ap.parse_args()
    if a.distributed:
        where = {} if a.distributed == "auto" else dict(zip(("coordinator_address", "num_processes", "process_id"),
                                                           a.distributed.split(",")))
        jax.distributed.initialize(**{k: v if k == "coordinator_address" else int(v) for k, v in where.items()})
    R = 10 if a.quick else a.R
    t_start = time.perf_counter()

    cols = design()
    groups = sorted(GROUPS)
    gv = lambda k: np.array([GROUPS[g][k] for g in cols["group"]])
    n = len(cols["h"])
    chi_max = float((C_TRUE * nu_of(cols)).max())
    assert chi_max < 0.8, f"C nu reaches {chi_max:.3f}: the design leaves the linear law's safe range"
    args = [cols[k] for k in ("d", "rho", "rho_g", "phi", "h", "omega")]
    true_depth = np.asarray(jaxpen.penetration_depth(*args, Kv=gv("Kv"), Kz0=gv("Kz0"), C=C_TRUE, g=G_ACC))
    exact_rel = float(np.max(np.abs(closed_form_depth(cols, gv("Kv"), gv("Kz0"), C_TRUE) / true_depth - 1)))

    names = [f"Kv[{g}]" for g in groups] + [f"Kz0[{g}]" for g in groups] + ["C"]
    truth = np.array([GROUPS[g]["Kv"] for g in groups] + [GROUPS[g]["Kz0"] for g in groups] + [C_TRUE])
    counts = {g: {"drops": int(np.sum(np.array(cols["group"]) == g)),
                  "spinning": int(np.sum((np.array(cols["group"]) == g) & (cols["omega"] != 0)))} for g in groups}
    print(f"calibration: R = {R}, seed = {a.seed}, {n} drops {counts}, noise {NOISE:.0%} lognormal, "
          f"max C nu = {chi_max:.3f}")
    print(f"closed form vs jaxpen.penetration_depth at the truth: max relative difference {exact_rel:.2e}")

    noise = np.random.default_rng(a.seed).standard_normal((R, n))
    objectives = ("depths", "ratios")
    base = Baseline(cols, groups)
    k = len(names)

    def replica(i):
        """One replica's row: per objective (values, stderr, converged, seconds), then
        the baseline's (values, converged, seconds)."""
        delta = true_depth * np.exp(NOISE * noise[i])
        data = jaxpen.Dataset.from_columns({**cols, "delta": delta, "sigma": NOISE * delta})
        row = []
        for o in objectives:
            t = time.perf_counter()
            res = jaxpen.fit(data, objective=o)
            assert list(res.names) == names, res.names
            row += [res.values, res.stderr, [res.converged, time.perf_counter() - t]]
        t = time.perf_counter()
        values, ok = base.fit(np.log(delta))
        return np.concatenate(row + [values, [ok, time.perf_counter() - t]])

    rows = jaxpen.model.map_replicas(replica, R)  # over the processes of a --distributed run
    fits = {}
    for j, o in enumerate(objectives):
        r = rows[:, j * (2 * k + 2):(j + 1) * (2 * k + 2)]
        fits[o] = {"values": r[:, :k], "stderr": r[:, k:2 * k], "converged": r[:, 2 * k] > 0, "seconds": r[:, -1]}
    base_values, base_ok, base_seconds = rows[:, -k - 2:-2], rows[:, -2] > 0, rows[:, -1]
    if jax.process_index() != 0:  # the first process reports
        return
    rms_base = np.sqrt(np.mean((base_values - truth) ** 2, axis=0))
    # Same likelihood, two optimisers: they should agree far inside one stderr.
    agree = np.max(np.abs(fits["depths"]["values"] - base_values) / fits["depths"]["stderr"])

    t_cov = {f"{z:g}": float(2 * student_t.cdf(z, n - k) - 1) for z in (Z68, Z95)}
    se_binom = {"68": float(np.sqrt(0.6827 * 0.3173 / R)), "95": float(np.sqrt(0.95 * 0.05 / R))}
    print(f"baseline (scipy least_squares, closed form): converged {base_ok.sum()}/{R}, "
          f"{np.mean(base_seconds):.3f} s/fit; max |jaxpen depths - baseline| / stderr = {agree:.1e}")
    print(f"binomial SE of a coverage at R = {R}: {se_binom['68']:.3f} (68.27 %), {se_binom['95']:.3f} (95 %); "
          f"if z ~ t(n - k = {n - k}): P(|z| <= 1) = {t_cov['1']:.4f}, P(|z| <= 1.96) = {t_cov['1.96']:.4f}")

    report = {"settings": {"R": R, "seed": a.seed, "n_drops": n, "groups": counts, "noise": NOISE,
                           "max_C_nu": chi_max, "intervals": "+-1 and +-1.96 stderr (68.27 % and 95 %)"},
              "truth": dict(zip(names, truth.tolist())), "closed_form_max_rel_diff": exact_rel,
              "binomial_se": se_binom, "t_coverage": t_cov, "targets": TARGETS,
              "baseline": {"converged": float(base_ok.mean()), "seconds_per_fit": float(np.mean(base_seconds)),
                           "rms": dict(zip(names, rms_base.tolist())), "max_abs_diff_over_stderr": float(agree)},
              "objectives": {}}
    for o in objectives:
        f = fits[o]
        s = summarize(f["values"], f["stderr"], truth, rms_base)
        first, rest = f["seconds"][0], f["seconds"][1:] if R > 1 else f["seconds"]
        print(f"\nobjective {o!r}: converged {f['converged'].sum()}/{R}, {np.mean(rest):.3f} s/fit "
              f"(first, with compile: {first:.1f} s)")
        print(f"  {'param':9s} {'truth':>7s} {'cov68':>6s} {'cov95':>6s} {'mean z':>7s} {'sd z':>6s} "
              f"{'RMS err':>9s} {'RMS/scipy':>9s}" + ("   cov95 sd_z  RMS" if o == "depths" else ""))
        per = {}
        for j, name in enumerate(names):
            per[name] = {key: float(v[j]) for key, v in s.items()}
            line = (f"  {name:9s} {truth[j]:7.4g} {s['cov68'][j]:6.3f} {s['cov95'][j]:6.3f} {s['mean_z'][j]:7.3f} "
                    f"{s['sd_z'][j]:6.3f} {s['rms'][j]:9.3g} {s['rms_ratio'][j]:9.3f}")
            if o == "depths":
                per[name]["pass"] = verdicts(s, j)
                line += "   " + "  ".join("PASS" if ok else "MISS" for ok in per[name]["pass"].values())
            print(line)
        report["objectives"][o] = {"converged": float(f["converged"].mean()),
                                   "seconds_per_fit": float(np.mean(rest)), "first_fit_seconds": float(first),
                                   "params": per}
    report["wall_seconds"] = time.perf_counter() - t_start
    print(f"\ntargets (depths): 95 % coverage in {TARGETS['cov95']}, sd(z) in {TARGETS['sd_z']}, "
          f"RMS / scipy <= {TARGETS['rms_ratio']}; wall time {report['wall_seconds']:.0f} s")
    text = json.dumps(report, indent=1) + "\n"  # serialised even in --quick, so the smoke check covers it
    if not a.quick:
        OUT.parent.mkdir(parents=True, exist_ok=True)
        OUT.write_text(text)
        print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
