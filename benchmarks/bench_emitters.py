"""XLA's two CPU code generators on jaxpen's programs (jaxpen/_runtime/xla.py).

Run:  python benchmarks/bench_emitters.py [--n 1024] [--repeats 7]

The same public-API programs, jitted twice in one process: with the default fusion
emitters, and with the elemental emitters (``xla_cpu_use_fusion_emitters=False``,
what the command line and the test suite use). For each: the XLA compile time (tracing is shared), the run
time (best of --repeats, interleaved), and the largest relative difference of
their outputs. Programs: the depth of n random drops, and its Jacobian in
(Kv, Kz0, C) by jax.jacfwd.
"""

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxpen

SETTINGS = {"fusion (default)": None, "elemental": {"xla_cpu_use_fusion_emitters": False}}


def drops(n, seed=0):
    rng = np.random.default_rng(seed)
    return dict(d=rng.uniform(0.01, 0.08, n), rho=rng.uniform(1000.0, 15000.0, n),
                h=rng.uniform(0.001, 1.0, n), omega=rng.uniform(0.0, 10.0, n))


def depth(k, x):
    return jaxpen.penetration_depth(x["d"], x["rho"], 2500.0, 0.6, x["h"], x["omega"], Kv=k[0], Kz0=k[1], C=k[2])


PROGRAMS = {"depth": depth, "Jacobian (jacfwd in Kv, Kz0, C)": jax.jacfwd(depth)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    x = {k: jnp.asarray(v) for k, v in drops(a.n).items()}
    k = jnp.array([0.39, 7.2, 0.08])
    for name, fn in PROGRAMS.items():
        compiled, out = {}, {}
        for s, opts in SETTINGS.items():
            lowered = jax.jit(fn, compiler_options=opts).lower(k, x)  # traced once: the second is cached
            t = time.perf_counter()
            compiled[s] = lowered.compile()
            print(f"{name}, {s}: XLA compile {time.perf_counter() - t:.2f} s", flush=True)
            out[s] = np.asarray(compiled[s](k, x))
        runs = {s: [] for s in SETTINGS}
        for _ in range(a.repeats):
            for s, c in compiled.items():
                t = time.perf_counter()
                jax.block_until_ready(c(k, x))
                runs[s].append(time.perf_counter() - t)
        base, other = (out[s] for s in SETTINGS)
        diff = np.max(np.abs(other - base) / np.abs(base))
        us = {s: 1e6 * min(v) / a.n for s, v in runs.items()}
        print(f"{name}: run " + ", ".join(f"{s} {u:.1f} us/drop" for s, u in us.items())
              + f"; elemental / fusion {us['elemental'] / us['fusion (default)']:.2f}; max rel diff {diff:.1e}")


if __name__ == "__main__":
    main()
