"""XLA settings of a process that jaxpen owns (the command line; the test suite).

XLA's CPU backend has two code generators. On jaxpen's programs the older
elemental emitters (``--xla_cpu_use_fusion_emitters=false``) compile faster than
the default fusion emitters (25 % on the solver's depth and Jacobian, 42 % summed
over the test suite's 800 programs) and give the same numbers to 1 ulp; they run
the plain depth about 30 % faster and its Jacobian about 25 % slower (measured by
``python benchmarks/bench_emitters.py``). A command waits far longer for compiles
than for runs, so the command line asks for them. A library must not change the
XLA settings of its user's process, so ``import jaxpen`` leaves them alone; it
asks for the elemental emitters only in the one program where they are faster
both ways, `penetration`'s concrete blocks (`elemental`, a per-program option).
"""

import importlib.metadata
import os

_OPTION = "xla_cpu_use_fusion_emitters"  # False: the elemental emitters
FAST_COMPILE = f"--{_OPTION}=false"


def _applies(flags):
    """Whether to ask for the elemental emitters: on the jaxlib version they were
    measured on (0.10: an XLA_FLAGS entry that XLA does not know aborts the
    process), unless XLA_FLAGS `flags` sets the emitters itself."""
    try:
        version = tuple(int(x) for x in importlib.metadata.version("jaxlib").split(".")[:2])
    except (importlib.metadata.PackageNotFoundError, ValueError):
        return False
    return version == (0, 10) and _OPTION not in flags


def with_fast_compile(flags):
    """XLA_FLAGS (a string, maybe empty) with `FAST_COMPILE` added where it applies."""
    return f"{flags} {FAST_COMPILE}".strip() if _applies(flags) else flags


def elemental():
    """compiler_options of one program for the elemental emitters; None where the
    process's XLA_FLAGS already decide (as the command line's do) or where they
    were not measured. Read when first needed: the command line sets XLA_FLAGS
    after jaxpen is imported, before JAX starts its backend."""
    return {_OPTION: False} if _applies(os.environ.get("XLA_FLAGS", "")) else None
