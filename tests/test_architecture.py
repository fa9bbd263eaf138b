"""The modules' import graph, read from the source (every import, those inside
functions included): every module sits in one layer of the Architecture page and
imports only its own layer and those below, with no cycle; no module is longer
than 500 lines. And `import jaxpen` stays light: the solvers and optimisers load
when first used."""

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "jaxpen"

# The layers, top to bottom (docs/architecture.md): a module may import its own
# layer and those below it.
LAYERS = (
    {"__main__", "_cli", "_cli_predict", "_cli_sample"},  # the command line
    {"__init__", "model", "priors"},                                # the public namespaces
    {"_compare", "_plan", "_fisher"},                     # studies on fits
    {"_result", "_fit_file", "_predict", "_report", "_plots", "_surface", "_bootstrap", "_profile", "_stepwise",
     "_posterior", "_posterior_report", "_posterior_plots"},  # a fit, its views, its posterior
    {"_objective", "_optimize", "_stats", "_params", "_special",
     "_sample", "_priors", "_diagnostics"},               # the fit's machinery, the sampler
    {"_api", "_design", "_design_search"},                # SI prediction and inverse design
    {"_data", "_values", "_plausible"},                   # data sets
    {"_checks"},                                          # the input-check table
    {"_runtime", "_cache", "_xla"},                       # the process runtime
    {"_solve", "_exact", "_spin", "_scaling", "_precision"},  # the model
    {"_io", "_outdir", "_style"},                         # files, output folders, the look of figures
)
LAYER = {m: i for i, layer in enumerate(LAYERS) for m in layer}


def imports(path):
    """The jaxpen modules that the file at path imports ("__init__" for the package)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "jaxpen":
                    out.add(parts[1] if len(parts) > 1 else "__init__")
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0 and not (node.module or "").startswith("jaxpen"):
                continue
            parts = (node.module or "").split(".")[1 if node.level == 0 else 0:]
            parts = [p for p in parts if p]
            if parts:
                out.add(parts[0])
            else:  # from . import a, b (or from jaxpen import a, b)
                names = {alias.name for alias in node.names}
                modules = {n for n in names if (PACKAGE / f"{n}.py").exists()}
                out |= modules or {"__init__"}
                if names - modules:
                    out.add("__init__")
    return out


def graph():
    return {p.stem: imports(p) - {p.stem} for p in sorted(PACKAGE.glob("*.py"))}


def cycles(edges):
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_every_module_imports_only_its_layer_and_those_below():
    edges = graph()
    assert set(edges) == set(LAYER), set(edges) ^ set(LAYER)  # a new module gets a layer
    up = {(m, n) for m, targets in edges.items() for n in targets if LAYER[n] < LAYER[m]}
    assert not up, sorted(up)


def test_no_module_is_longer_than_500_lines():
    long = {p.name: n for p in PACKAGE.glob("*.py") if (n := len(p.read_text().splitlines())) > 500}
    assert not long, long


def test_the_graph_sees_imports_inside_functions_and_cycles(tmp_path):
    module = tmp_path / "m.py"
    module.write_text("import numpy\nfrom . import _io\n\ndef f():\n    from ._objective import x\n"
                      "    import jaxpen._api\n    from jaxpen import _cache\n")
    assert imports(module) == {"_io", "_objective", "_api", "_cache"}
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycle():
    assert not cycles(graph())


def test_import_jaxpen_loads_no_solver_nor_optimiser():
    code = ("import sys, jaxpen; print(' '.join(sorted(m for m in ('equinox', 'diffrax', 'optax', 'optimistix', "
            "'matplotlib', 'scipy') if m in sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=PACKAGE.parent).stdout
    assert out.strip() == ""


def test_the_layer_walk_uses_these_layers():
    """benchmarks/layer_walk.py (the Architecture page's walk) keeps a copy of the table."""
    tree = ast.parse((PACKAGE.parent / "benchmarks" / "layer_walk.py").read_text())
    (table,) = [n.value for n in tree.body if isinstance(n, ast.Assign) and n.targets[0].id == "LAYERS"]
    assert ast.literal_eval(table) == LAYER
