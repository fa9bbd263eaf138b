"""Benchmark: the cost per drop of every stage of `jaxpen fit` as the data grow.

Run:  python benchmarks/bench_stages.py [--n 1000,10000,100000] [--bootstrap 20]

For each n, a CSV of n simulated drops (one bed, the linear law: the paper's four
spheres at 8 heights and 5 spins, 0 to 20 rad/s, the configurations repeated to n
drops with 1.5 % lognormal noise and a sigma column) is fitted twice by the command
line, `jaxpen fit CSV --out DIR --bootstrap B --no-figures`, in fresh processes
sharing one cache folder: the second run is warm (its kernels exported and
compiled by the first). The warm run's report gives each stage's seconds (reading
the data, the joint fit, the stepwise fit, the bootstrap, the profile intervals,
fit.json and predictions). Prints seconds per drop and their ratio to the smallest
n's, with the target (within 3x) as PASS/MISS. With --cold-only each n is fitted once,
in a fresh cache: its stages include their compiles (an upper bound on the warm
time; at 10^6 drops a second run would double an hour's work).
"""

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile

import numpy as np

import jaxpen

TRUTH = {"Kv": 0.39, "Kz0": 7.2, "C": 0.08}
SPHERES = [(0.02, 14920.0), (0.025, 8160.0), (0.03, 7710.0), (0.08, 1150.0)]  # the paper's d [m], rho [kg/m^3]


def write_csv(path, n, seed=0):
    rng = np.random.default_rng(seed)
    d, rho, h, omega = (np.array(v) for v in zip(*[(d, rho, h, w) for d, rho in SPHERES
                                                  for h in np.geomspace(0.01, 0.4, 8)
                                                  for w in np.linspace(0.0, 20.0, 5)]))
    idx = np.arange(n) % d.size
    d, rho, h, omega = d[idx], rho[idx], h[idx], omega[idx]
    depth = np.asarray(jaxpen.penetration_depth(d, rho, 2500.0, 0.6, h, omega, **TRUTH))
    delta = depth * np.exp(0.015 * rng.standard_normal(n))
    cols = {"d": d, "rho": rho, "rho_g": np.full(n, 2500.0), "phi": np.full(n, 0.6), "h": h, "omega": omega,
            "delta": delta, "sigma": 0.015 * delta}
    with open(path, "w") as f:
        f.write(",".join(cols) + "\n")
        f.writelines(",".join(map(repr, row)) + "\n" for row in zip(*(v.tolist() for v in cols.values())))


def stages(csv, out, cache, bootstrap):
    """{stage: seconds} of a `jaxpen fit` run, from its report's timing line."""
    env = {**os.environ, "JAXPEN_CACHE": cache}
    cmd = [sys.executable, "-m", "jaxpen._cli.main", "fit", csv, "--out", out, "--bootstrap", str(bootstrap),
           "--no-figures"]
    text = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
    line = next(s for s in text.splitlines() if s.startswith("Time: "))
    return {k: float(v) for k, v in re.findall(r"([a-z.][a-z. ]*?) ([0-9.]+) s", line[len("Time: "):])}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", default="1000,10000,100000", help="drop counts")
    ap.add_argument("--bootstrap", type=int, default=20, help="bootstrap refits per run")
    ap.add_argument("--cold-only", action="store_true", help="one run per n, in a fresh cache (compiles included)")
    a = ap.parse_args()
    sizes = [int(s) for s in a.n.split(",")]
    work = tempfile.mkdtemp(prefix="jaxpen-stages-")
    cache = os.path.join(work, "cache")
    rows = {}
    for n in sizes:
        csv = os.path.join(work, f"drops_{n}.csv")
        write_csv(csv, n)
        for run in ("cold",) if a.cold_only else ("cold", "warm"):
            rows[n] = stages(csv, os.path.join(work, f"out_{n}_{run}"), cache + (str(n) if a.cold_only else ""),
                             a.bootstrap)
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # [kB]
        print(f"n = {n}: " + ", ".join(f"{k} {v:.2f} s" for k, v in rows[n].items())
              + f"; peak memory of the runs so far {peak / 2**20:.2f} GB", flush=True)
    ref = min(sizes)
    print(f"\n{'cold' if a.cold_only else 'warm'} seconds per drop, and their ratio to n = {ref} (target <= 3x)")
    for stage in rows[ref]:
        per = {n: rows[n].get(stage, np.nan) / n for n in sizes}
        ratios = [per[n] / per[ref] for n in sizes]
        verdict = "PASS" if max(ratios) <= 3 else "MISS"
        print(f"{stage:26} " + "  ".join(f"{n}: {per[n] * 1e6:9.1f} us ({r:4.2f}x)" for n, r in zip(sizes, ratios))
              + f"  {verdict}")


if __name__ == "__main__":
    main()
