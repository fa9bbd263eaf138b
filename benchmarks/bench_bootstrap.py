"""Benchmark: B parametric-bootstrap refits as one vmapped computation
(`JointFit.bootstrap`, the `jaxpen fit --bootstrap B` path) against a loop of full
`jaxpen.fit` calls on the same resampled data sets, as a user would loop over
resampled files.

Run:  python benchmarks/bench_bootstrap.py [--B 200] [--n-single 20] [--seed 0]

On the shipped data set (`jaxpen.load_example()`, Kv[dem] fixed at 0.68 as
`jaxpen fit` does), with res = jaxpen.fit(...):
  1. vmapped: res.bootstrap(B, scheme="parametric", seed) (fixed-step
     Levenberg-Marquardt refits from the optimum), called twice: the first call
     compiles, the second is timed;
  2. loop of full fits: resample b is a Dataset (Dataset.from_columns) with
     delta* = res.predicted * exp(e), e ~ N(0, (s_hat sigma / delta)^2), s_hat =
     res.residual_scatter, sigma* = delta* sigma / delta (the relative errors the
     parametric scheme keeps), drawn with the same seeded generator, so these are
     the resamples the vmapped refits see; each is fitted by jaxpen.fit warm-started
     at res's values. The first --n-single are timed and the time scaled to B; their
     values are compared with the vmapped refits of the same resamples.
Prints times, their ratio, and the percentile intervals beside the Gauss-Newton errors.
"""

import argparse
import time

import numpy as np

import jaxpen

FIXED = jaxpen.EXAMPLE_FIXED


def timed(f):
    t = time.perf_counter()
    out = f()
    return out, time.perf_counter() - t


def resamples(res, B, seed):
    """The B parametric resamples of `res` as Datasets, drawn as `res.bootstrap`
    draws them: one (B, N) standard normal block from default_rng(seed)."""
    c = res.data.columns
    rel = c["sigma"] / c["delta"] if c["sigma"] is not None else np.ones(res.data.n)
    e = res.residual_scatter * rel * np.random.default_rng(seed).standard_normal((B, res.data.n))
    inputs = {k: c[k] for k in ("d", "rho", "rho_g", "phi", "h", "omega", "g")}
    for b in range(B):
        delta = res.predicted * np.exp(e[b])
        cols = {"group": res.data.group, **inputs, "delta": delta}
        if c["sigma"] is not None:
            cols["sigma"] = rel * delta
        yield jaxpen.Dataset.from_columns(cols, name=f"resample {b}")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--B", type=int, default=200)
    p.add_argument("--n-single", type=int, default=20, help="resamples timed for the loop of full fits")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    n_single = min(a.n_single, a.B)

    res = jaxpen.fit(jaxpen.load_example(), fix=FIXED)  # also compiles the fit kernel for the loop
    print(f"{res.data.n} drops, B = {a.B} (parametric, seed {a.seed}); parameters {res.names}; fixed {FIXED}")

    # the first call compiles the vmapped refit (once per B)
    _, t_first = timed(lambda: res.bootstrap(a.B, seed=a.seed))
    boot, t_vm = timed(lambda: res.bootstrap(a.B, seed=a.seed))

    start = {n: float(v) for n, v in zip(res.names, res.values) if n not in FIXED}
    data = list(resamples(res, n_single, a.seed))  # built outside the timed loop
    t = time.perf_counter()
    single = [jaxpen.fit(ds, fix=FIXED, start=start) for ds in data]
    t_single = (time.perf_counter() - t) / n_single * a.B
    loop = np.stack([f.values for f in single])
    both = boot.converged[:n_single] & np.array([f.converged for f in single])
    agree = np.max(np.abs(boot.values[:n_single][both] / loop[both] - 1)) if both.any() else np.nan

    print(f"\n== refitting {a.B} resampled data sets ==")
    print(f"vmapped (one computation):  {t_vm:8.2f} s   (Bootstrap.seconds {boot.seconds:.2f} s; "
          f"first call incl. compile: {t_first:.1f} s)")
    print(f"loop of full jaxpen.fit:    {t_single:8.2f} s   (timed on {n_single}, scaled to {a.B}: "
          f"{t_single / a.B * 1e3:.0f} ms per fit)")
    print(f"ratio loop of fits / vmapped: {t_single / t_vm:.2f}x")
    print(f"converged: vmapped {int(boot.converged.sum())}/{a.B}, loop {sum(f.converged for f in single)}/{n_single}; "
          f"on the {int(both.sum())} resamples both fitted and both converged, values agree to {agree:.1e} (relative)")
    print(f"\n{'parameter':<18}{'value':>11}{'GN stderr':>12}{'2.5 %':>12}{'97.5 %':>12}{'boot. sd':>11}")
    for i, n in enumerate(res.names):
        if n not in FIXED:
            print(f"{n:<18}{res.values[i]:>11.5g}{res.stderr[i]:>12.4g}{boot.low[i]:>12.5g}{boot.high[i]:>12.5g}"
                  f"{boot.sd[i]:>11.4g}")


if __name__ == "__main__":
    main()
