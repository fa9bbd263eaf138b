"""The import graph, read from the source (every import, those inside functions
included): every module sits in the layer of its subpackage (the table of
docs/architecture.md, read here) and imports only its own layer and those below,
with no cycle among modules; no module is longer than 500 lines. And `import
jaxpen` stays light: the solvers and optimisers load when first used."""

import ast
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PACKAGE = REPO / "jaxpen"


def table(page=REPO / "docs" / "architecture.md"):
    """The layers of the Architecture page's table, top to bottom: each the units
    (a subpackage of jaxpen/ or a module at its top) named in code spans in its
    second column."""
    rows = re.findall(r"^\|[^|\n]+\|([^|\n]+)\|", page.read_text().split("## The layers, top to bottom")[1], re.M)
    return [units for row in rows if (units := re.findall(r"`([\w.]+)`", row))]


def layers():
    """{unit: layer index, 0 at the top}, from `table`."""
    return {u: i for i, row in enumerate(table()) for u in row}


def module_name(path):
    """A file's module, relative to jaxpen and dotted ("_fit.result", "model",
    "_fit.__init__" for a subpackage's own file)."""
    return ".".join(path.relative_to(PACKAGE).with_suffix("").parts)


def unit(module):
    """The layer unit of a module: its subpackage, or itself at the top."""
    first = module.split(".")[0]
    return first if (PACKAGE / first).is_dir() else module


def _resolve(here, level, module, names):
    """The jaxpen modules that `from <level dots><module> import names` in module
    `here` names."""
    if level == 0:
        parts = module.split(".")[1:]
    else:
        parts = here.split(".")[:-level] + [p for p in (module or "").split(".") if p]
    folder = PACKAGE.joinpath(*parts)
    if folder.is_dir():  # a package: its modules imported by name, else its __init__
        found = {".".join(parts + [n]) for n in names if (folder / f"{n}.py").exists()}
        return found | ({".".join(parts + ["__init__"])} if set(names) - {n.split(".")[-1] for n in found} else set())
    return {".".join(parts)}


def imports(path, here=None):
    """The jaxpen modules that the file at path imports (dotted, as `module_name`)."""
    here = here or module_name(path)
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {".".join(a.name.split(".")[1:]) or "__init__" for a in node.names
                    if a.name.split(".")[0] == "jaxpen"}
        elif isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").split(".")[0] == "jaxpen"):
            out |= _resolve(here, node.level, node.module, [a.name for a in node.names])
    return {m.removesuffix(".__init__") if m != "__init__" else m for m in out}


def graph():
    """{module: the modules it imports}, every module of jaxpen."""
    modules = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
    return {m.removesuffix(".__init__"): imports(p, m) - {m.removesuffix(".__init__")} for m, p in modules.items()}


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
    layer, edges = layers(), graph()
    assert {unit(m) for m in edges} == set(layer), {unit(m) for m in edges} ^ set(layer)  # a new package gets a layer
    up = {(m, n) for m, targets in edges.items() for n in targets if layer[unit(n)] < layer[unit(m)]}
    assert not up, sorted(up)


def test_no_module_is_longer_than_500_lines():
    long = {str(p.relative_to(PACKAGE)): n for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 500}
    assert not long, long


def test_the_graph_sees_imports_inside_functions_and_cycles(tmp_path):
    module = tmp_path / "m.py"  # read as if it were jaxpen/_fit/result.py
    module.write_text("import numpy\nfrom . import plots\nfrom .. import model\nfrom .._files.io import x\n\n"
                      "def f():\n    from .._inference import objective as _objective\n    import jaxpen._si.api\n"
                      "    from jaxpen._runtime import cache\n    from jaxpen import fit\n")
    assert imports(module, "_fit.result") == {"_fit.plots", "model", "_files.io", "_inference.objective", "_si.api",
                                              "_runtime.cache", "__init__"}
    assert unit("_fit.plots") == "_fit" and unit("model") == "model"
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycle():
    assert not cycles(graph())


def test_import_jaxpen_loads_no_solver_nor_optimiser():
    code = ("import sys, jaxpen; print(' '.join(sorted(m for m in ('equinox', 'diffrax', 'optax', 'optimistix', "
            "'matplotlib', 'scipy') if m in sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=PACKAGE.parent).stdout
    assert out.strip() == ""


def test_the_table_names_each_unit_once_in_order():
    named = [u for row in table() for u in row]
    assert len(named) == len(set(named)), named
    assert layers()["_cli"] == 0 and layers()["_files"] == max(layers().values())
