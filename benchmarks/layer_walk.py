"""The walk of `jaxpen compare`'s data from the command line to the ODE kernel,
layer by layer (the Architecture section of the docs).

It runs the `jaxpen` console script in this process (`jaxpen compare --folds 2
--no-figures` on the shipped data, into a temporary folder) under a profiler,
takes the call stack at the first call of the ODE solve, and prints the jaxpen
frames on it with each module's layer (0 = top). A "climb" is a step from a
module to one of a higher layer: a call that goes back up. It counts them twice:
every climb, and the climbs that are not the runtime running a function it was
handed (a callback through an argument, as `map` runs its function), which no
import makes.

Run:  python benchmarks/layer_walk.py
"""

import importlib.metadata
import importlib.util
import inspect
import sys
import tempfile
from pathlib import Path

# the layers of the Architecture page's table, as tests/test_architecture.py reads them
_spec = importlib.util.spec_from_file_location("architecture", Path(__file__).parents[1] / "tests" /
                                               "test_architecture.py")
architecture = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(architecture)
LAYERS = architecture.layers()
RUNTIME = {"_runtime.batching", "_runtime.cache"}  # modules that run functions they are handed
TARGET = "_solve_to_stop"  # the ODE solve: the kernel's innermost jaxpen function


def main():
    seen = {}

    def profiler(frame, event, arg):
        if event == "call" and frame.f_code.co_name == TARGET and "stack" not in seen:
            seen["stack"] = [(f.frame.f_globals.get("__name__", ""), f.function) for f in inspect.stack()][::-1]

    run = importlib.metadata.entry_points(group="console_scripts")["jaxpen"].load()
    with tempfile.TemporaryDirectory() as out:
        sys.argv = ["jaxpen", "compare", "--folds", "2", "--no-figures", "--out", out]
        sys.setprofile(profiler)
        try:
            run()
        except SystemExit:
            pass
        finally:
            sys.setprofile(None)
    path = [(m.removeprefix("jaxpen."), fn) for m, fn in seen["stack"] if m.startswith("jaxpen.")]
    print(f"{'layer':>5}  module.function")
    climbs, callbacks, prev = 0, 0, None
    for module, fn in path:
        layer = LAYERS[architecture.unit(module)]
        mark = ""
        if prev is not None and layer < LAYERS[architecture.unit(prev)]:
            climbs += 1
            callbacks += prev in RUNTIME
            mark = "  <- climb" + (" (the runtime runs the function it was handed)" if prev in RUNTIME else "")
        print(f"{layer:>5}  {module}.{fn}{mark}")
        prev = module
    print(f"\n{len(path)} jaxpen frames; {climbs} climbs, {climbs - callbacks} of them not a runtime callback")


if __name__ == "__main__":
    main()
