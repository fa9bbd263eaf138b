"""Benchmark: B bootstrap refits as one vmapped computation against loops of fits.

Run:  python benchmarks/bench_bootstrap.py [--B 200] [--scheme parametric]

On the shipped data set (Kv[dem] fixed, as `jaxpen fit` does), the same B
resampled data sets are refitted three ways:
  1. vmapped: `jaxpen._fit.bootstrap` (lax.map over vmapped groups of resamples of
     fixed-step Levenberg-Marquardt refits), the `jaxpen fit --bootstrap B` path;
  2. loop of the same jitted refit, one resample per call (same numbers);
  3. loop of full single fits (`fit_joint` warm-started at the optimum, as a user
     would loop over resampled files), timed on a subset and scaled to B.
Prints times (compile separated), ratios, and the intervals.
"""

import argparse
import time

import numpy as np

from jaxpen import _fit
from jaxpen._cli import SHIPPED, SHIPPED_FIXED
from jaxpen._data import load_csv


def timed(f):
    t = time.perf_counter()
    out = f()
    return out, time.perf_counter() - t


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--B", type=int, default=200)
    p.add_argument("--scheme", default="parametric", choices=["parametric", "bayesian", "cases"])
    p.add_argument("--n-single", type=int, default=20, help="resamples timed for the loop of full fits")
    a = p.parse_args()

    problem = _fit.prepare(load_csv(SHIPPED))
    fixed = SHIPPED_FIXED
    fit = _fit.fit_joint(problem, fixed=fixed)
    samples = _fit.resample(problem, fit, a.B, scheme=a.scheme, seed=0)
    print(f"{problem.ds.n} drops, B = {a.B} ({a.scheme}); parameters {fit.names}")

    # Each way runs twice: the first call compiles (the vmapped one per B).
    _, t_c1 = timed(lambda: _fit.bootstrap(problem, fit, samples, fixed=fixed))
    vm, t_vm = timed(lambda: _fit.bootstrap(problem, fit, samples, fixed=fixed))
    small = _fit.Resamples(*(x[:1] for x in samples))
    _, t_c2 = timed(lambda: _fit.bootstrap(problem, fit, small, fixed=fixed, vmapped=False))
    loop, t_loop = timed(lambda: _fit.bootstrap(problem, fit, samples, fixed=fixed, vmapped=False))
    agree = np.max(np.abs(vm["values"] / loop["values"] - 1))

    G = len(problem.groups)
    start = (fit.values[:G], fit.values[G:2 * G], fit.values[2 * G:])
    t = time.perf_counter()
    for b in range(a.n_single):
        ds_b = problem.data._replace(log_meas=samples.log_meas[b], log_ref=samples.log_ref[b])
        prob_b = _fit.Problem(**{**problem.__dict__, "data": ds_b})
        _fit.fit_joint(prob_b, start, fixed=fixed, rows=samples.weights[b])
    t_single = (time.perf_counter() - t) / a.n_single * a.B

    print(f"\n== refitting {a.B} resampled data sets ==")
    print(f"vmapped (one computation):        {t_vm:8.2f} s   (first call incl. compile: {t_c1:.1f} s)")
    print(f"loop of the same jitted refit:    {t_loop:8.2f} s   (first refit incl. compile: {t_c2:.1f} s)")
    print(f"loop of full single fits:         {t_single:8.2f} s   (timed on {a.n_single}, scaled)")
    print(f"ratios: loop of refits / vmapped {t_loop / t_vm:.2f}x | loop of fits / vmapped {t_single / t_vm:.2f}x")
    print(f"vmapped and looped refits agree to {agree:.1e} (relative); converged {int(vm['converged'].sum())}/{a.B}")
    print(f"\n{'parameter':<18}{'value':>11}{'GN stderr':>12}{'2.5 %':>12}{'97.5 %':>12}")
    for i, n in enumerate(fit.names):
        if n not in fixed:
            print(f"{n:<18}{fit.values[i]:>11.5g}{fit.stderr[i]:>12.4g}{vm['low'][i]:>12.5g}{vm['high'][i]:>12.5g}")


if __name__ == "__main__":
    main()
