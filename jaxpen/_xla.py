"""XLA settings of a process that jaxpen owns (the command line; the test suite).

XLA's CPU backend has two code generators. On jaxpen's programs the older
elemental emitters (``--xla_cpu_use_fusion_emitters=false``) compile faster than
the default fusion emitters (25 % on the solver's depth and Jacobian, 42 % summed
over the test suite's 800 programs) and give the same numbers to 1 ulp; they run
the plain depth about 30 % faster and its Jacobian about 25 % slower (measured by
``python benchmarks/bench_emitters.py``). A command waits far longer for compiles
than for runs, so the command line asks for them. A library must not change the
XLA settings of its user's process, so ``import jaxpen`` leaves them alone.
"""

import importlib.metadata

FAST_COMPILE = "--xla_cpu_use_fusion_emitters=false"


def with_fast_compile(flags):
    """XLA_FLAGS (a string, maybe empty) with `FAST_COMPILE` added, for the jaxlib
    version it was measured on (0.10: an XLA_FLAGS entry that XLA does not know
    aborts the process), and unless `flags` sets the emitters itself."""
    try:
        version = tuple(int(x) for x in importlib.metadata.version("jaxlib").split(".")[:2])
    except (importlib.metadata.PackageNotFoundError, ValueError):
        return flags
    if version != (0, 10) or "xla_cpu_use_fusion_emitters" in flags:
        return flags
    return f"{flags} {FAST_COMPILE}".strip()
