"""Time of the profile-likelihood intervals of a fit, after compiling.

Fits the shipped data set with the linear law (4 free parameters) and with the
saturating law (5), then times `JointFit.conf_interval()` (every free parameter's
95 % profile interval) twice per fit, the first time after the fit itself has
compiled the kernel the profiles reuse, and prints the seconds, the number of
refits (profile points) and the intervals beside value +- 1.96 stderr.

Run:  python benchmarks/bench_profile.py
"""

import time

import jaxpen


def main():
    data = jaxpen.load_example()
    for law in ("linear", "saturating"):
        res = jaxpen.fit(data, fix=jaxpen.EXAMPLE_FIXED, spin_law=law)
        times = []
        for _ in range(2):
            res._caches["profiles"].clear()  # forget the profiles computed: time them again
            t0 = time.perf_counter()
            intervals = res.conf_interval()
            times.append(time.perf_counter() - t0)
        points = sum(p.values.size for p in res.profiles.values())
        print(f"{law}: {len(intervals)} intervals in {times[0]:.2f} s, again {times[1]:.2f} s "
              f"({points} profile points)")
        for name, iv in intervals.items():
            p = res.params[name]
            wald = "-" if p.stderr is None else f"[{p.value - 1.96 * p.stderr:.5g}, {p.value + 1.96 * p.stderr:.5g}]"
            print(f"  {name:<16} profile {str(iv):<24} value +- 1.96 stderr {wald}")


if __name__ == "__main__":
    main()
