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
import inspect
import sys
import tempfile

# module -> layer, top to bottom: the table of the Architecture page (and tests/test_architecture.py)
LAYERS = {
    "__main__": 0, "_cli": 0, "_cli_predict": 0, "_cli_sample": 0,
    "__init__": 1, "model": 1, "priors": 1,
    "_compare": 2, "_plan": 2, "_fisher": 2,
    "_result": 3, "_fit_file": 3, "_predict": 3, "_report": 3, "_plots": 3, "_surface": 3, "_bootstrap": 3,
    "_profile": 3,
    "_stepwise": 3, "_posterior": 3, "_posterior_report": 3, "_posterior_plots": 3,
    "_objective": 4, "_optimize": 4, "_stats": 4, "_params": 4, "_special": 4, "_sample": 4, "_priors": 4,
    "_diagnostics": 4,
    "_api": 5, "_design": 5, "_design_search": 5,
    "_data": 6, "_values": 6, "_plausible": 6,
    "_checks": 7,
    "_runtime": 8, "_cache": 8, "_xla": 8,
    "_solve": 9, "_exact": 9, "_spin": 9, "_scaling": 9, "_precision": 9,
    "_io": 10, "_outdir": 10, "_style": 10,
}
RUNTIME = {"_runtime", "_cache"}  # modules that run functions they are handed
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
    path = [(m.rsplit(".", 1)[-1], fn) for m, fn in seen["stack"] if m.startswith("jaxpen")]
    print(f"{'layer':>5}  module.function")
    climbs, callbacks, prev = 0, 0, None
    for module, fn in path:
        layer = LAYERS[module]
        mark = ""
        if prev is not None and layer < LAYERS[prev]:
            climbs += 1
            callbacks += prev in RUNTIME
            mark = "  <- climb" + (" (the runtime runs the function it was handed)" if prev in RUNTIME else "")
        print(f"{layer:>5}  {module}.{fn}{mark}")
        prev = module
    print(f"\n{len(path)} jaxpen frames; {climbs} climbs, {climbs - callbacks} of them not a runtime callback")


if __name__ == "__main__":
    main()
