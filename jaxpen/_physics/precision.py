"""float64 as a checked precondition.

`import jaxpen` switches JAX's float64 mode on for the process: the depth is solved
to rtol 1e-12 and the fit's statistics difference losses near their rounding, which
float32 (7 digits) cannot hold. Code that turns the mode off after the import would
get float32 results, or a solver that fails for want of precision, without a word;
so every public entry point checks the mode when it is called (`check_x64`, its
first statement: a wrapper would add a frame to its warnings' stack level) and
refuses otherwise.
"""

import jax

FIX = "turn it back on with jax.config.update('jax_enable_x64', True) (or set JAX_ENABLE_X64=1)"


class PrecisionError(RuntimeError):
    """Raised when jaxpen is called with JAX's float64 mode turned off.

    `import jaxpen` turns the mode on; every public entry point checks that it is
    still on when called, and raises this (a `RuntimeError`) naming the entry point
    otherwise. The message says how to turn it back on:
    ``jax.config.update('jax_enable_x64', True)`` (or set ``JAX_ENABLE_X64=1``).
    """


def check_x64(what):
    """Raise `PrecisionError` naming `what` unless JAX's float64 mode is on."""
    if not jax.config.jax_enable_x64:
        raise PrecisionError(f"{what}: jaxpen computes in float64, but JAX's float64 mode (jax_enable_x64) is off, "
                             f"turned off after jaxpen was imported; {FIX}")
