"""Command line: `jaxpen predict`, `jaxpen fit`."""

import argparse
import os
import sys


def _use_compilation_cache():
    # A second run of the command line loads compiled solvers from disk.
    import jax

    path = os.environ.get("JAXPEN_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "jaxpen", "xla"))
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def _predict_one(a):
    import numpy as np

    import jaxpen

    out = jaxpen.penetration(
        a.d, a.rho, a.rho_g, a.phi, a.h, a.omega, Kv=a.Kv, Kz0=a.Kz0, C=a.C, g=a.g, method=a.method
    )
    print(f"depth      delta  = {1e3 * float(out.depth):.4f} mm")
    print(f"           delta~ = {float(out.depth_tilde):.6g}  (L = {1e3 * float(out.L):.4f} mm)")
    print(f"spin ratio nu     = {float(out.nu):.6g}  (Kz(nu) = {float(out.Kz):.6g})")
    if np.isfinite(out.t_stop):
        print(f"stop time         = {1e3 * float(out.t_stop):.4f} ms")


def main(argv=None):
    p = argparse.ArgumentParser(prog="jaxpen", description="Penetration of (spinning) spheres into granular beds.")
    sub = p.add_subparsers(dest="cmd", required=True)
    pr = sub.add_parser("predict", help="depth of one drop given by flags (SI units)")
    for name, unit in [("d", "sphere diameter, m"), ("rho", "sphere density, kg/m^3"),
                       ("rho-g", "grain density, kg/m^3"), ("phi", "packing fraction"),
                       ("h", "drop height, m"), ("omega", "spin, rad/s")]:
        pr.add_argument(f"--{name}", type=float, required=name != "omega", default=0.0, help=unit)
    pr.add_argument("--Kv", type=float, required=True)
    pr.add_argument("--Kz0", type=float, required=True)
    pr.add_argument("--C", type=float, default=0.0, help="linear spin law chi = C nu (default 0)")
    pr.add_argument("--g", type=float, default=9.81, help="gravity, m/s^2")
    pr.add_argument("--method", choices=["ode", "exact"], default="ode")
    a = p.parse_args(argv)
    _use_compilation_cache()
    try:
        if a.cmd == "predict":
            _predict_one(a)
    except ValueError as e:
        print(f"jaxpen {a.cmd}: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
