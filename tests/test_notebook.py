"""The tutorial notebook (docs/tutorial.ipynb) runs as stored and shows what it stores.

Its code cells run in order in one namespace, as a Jupyter kernel runs them (the
notebook uses no IPython syntax), in a temporary folder with matplotlib's Agg backend.
Each cell shows what it printed and the value of its last line, as Jupyter does: HTML
where the value has a `_repr_html_` (the fit, the comparison, the posterior, the plan,
a pandas table), a PNG for a matplotlib figure. The check (slow tier, where it takes
about two minutes) compares each cell's printed text and the text of its HTML with the
stored outputs as the docs pages' outputs are compared (tests/test_docs.py: numbers to
the digits shown, `...` for any text), and wants a figure where one is stored.

When the library's output changes, run the notebook and store its outputs again, and
review the diff:

    python tests/test_notebook.py --write
"""

import ast
import base64
import contextlib
import html
import io
import json
import os
import re
import sys
import tempfile
from pathlib import Path

import pytest
from test_docs import _portable, compare

NOTEBOOK = Path(__file__).resolve().parent.parent / "docs" / "tutorial.ipynb"


def _text_of_html(markup):
    """The text a reader sees of an HTML block, one line per row or paragraph."""
    markup = re.sub(r"(?is)<(script|style).*?</\1>", "", markup)
    markup = re.sub(r"(?i)</(tr|p|div|li|h\d|pre|summary)>|<br\s*/?>", "\n", markup)
    markup = re.sub(r"(?i)</t[dh]>", " ", markup)
    return html.unescape(re.sub(r"<[^>]+>", "", markup))


def _display(value, work):
    """Jupyter's output of a cell whose last line has this value (None: nothing), with
    this machine's folders (the repository's, the working directory `work`) as `...`."""
    from matplotlib.figure import Figure

    if value is None:
        return None
    if isinstance(value, Figure):
        buf = io.BytesIO()
        value.savefig(buf, format="png", dpi=80)
        data = {"image/png": base64.b64encode(buf.getvalue()).decode(), "text/plain": [repr(value)]}
        return {"output_type": "display_data", "data": data, "metadata": {}}
    data = {"text/plain": _portable(repr(value), work).splitlines(keepends=True)}
    if hasattr(value, "_repr_html_"):
        data["text/html"] = _portable(value._repr_html_(), work).splitlines(keepends=True)
    return {"output_type": "execute_result", "data": data, "metadata": {}, "execution_count": None}


def run_notebook(path=NOTEBOOK):
    """The notebook's code cells run in order; returns [outputs of each code cell]
    in nbformat 4's form (a stream of what it printed, then its value's display)."""
    import matplotlib

    matplotlib.use("Agg")
    nb = json.loads(Path(path).read_text())
    namespace = {"__name__": "tutorial"}
    outputs = []
    old = os.getcwd()
    with tempfile.TemporaryDirectory() as work:
        os.chdir(work)
        try:
            for cell in nb["cells"]:
                if cell["cell_type"] != "code":
                    continue
                tree = ast.parse("".join(cell["source"]))
                last = tree.body.pop() if tree.body and isinstance(tree.body[-1], ast.Expr) else None
                out = io.StringIO()
                with contextlib.redirect_stdout(out):
                    exec(compile(tree, str(path), "exec"), namespace)
                    value = eval(compile(ast.Expression(last.value), str(path), "eval"), namespace) if last else None
                cell_out = []
                if out.getvalue():
                    text = _portable(out.getvalue(), work)
                    cell_out.append({"output_type": "stream", "name": "stdout",
                                     "text": text.splitlines(keepends=True)})
                shown = _display(value, work)
                if shown is not None:
                    cell_out.append(shown)
                outputs.append(cell_out)
        finally:
            os.chdir(old)
            import matplotlib.pyplot as plt

            plt.close("all")
    return nb, outputs


_SECONDS = re.compile(r"\b\d+(\.\d+)? s \(compiling")  # a run's wall time, which no two runs share


def _shown(output):
    """(kind, text) of a stored or fresh output: its printed text, its HTML's text
    (the plain repr where there is no HTML), or "figure"; wall times as `...`."""
    if output["output_type"] == "stream":
        kind, text = "text", "".join(output["text"])
    elif "image/png" in output["data"]:
        return "figure", ""
    elif "text/html" in output["data"]:
        kind, text = "html", _text_of_html("".join(output["data"]["text/html"]))
    else:
        kind, text = "plain", "".join(output["data"]["text/plain"])
    return kind, _SECONDS.sub("... s (compiling", text)


@pytest.mark.slow
def test_the_tutorial_shows_what_it_stores():
    nb, fresh = run_notebook()
    stored = [c.get("outputs", []) for c in nb["cells"] if c["cell_type"] == "code"]
    assert len(stored) == len(fresh)
    problems = []
    for i, (want, got) in enumerate(zip(stored, fresh)):
        want, got = [_shown(o) for o in want], [_shown(o) for o in got]
        if [k for k, _ in want] != [k for k, _ in got]:
            problems.append(f"code cell {i}: stored outputs {[k for k, _ in want]}, shown {[k for k, _ in got]}")
            continue
        for (kind, w), (_, g) in zip(want, got):
            problems += [f"code cell {i} ({kind}): {p}" for p in compare(w, g)]
    hint = "If the library's output changed: python tests/test_notebook.py --write"
    assert not problems, "\n".join(problems + [hint])


def test_the_tutorial_is_a_notebook_whose_outputs_are_stored():
    """Fast: nbformat 4, every code cell with its outputs, no error output."""
    nb = json.loads(NOTEBOOK.read_text())
    assert nb["nbformat"] == 4 and nb["metadata"]["kernelspec"]["language"] == "python"
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert code and all(c["outputs"] for c in code), "run: python tests/test_notebook.py --write"
    assert not [o for c in code for o in c["outputs"] if o["output_type"] == "error"]


def write():
    nb, outputs = run_notebook()
    cells = iter(outputs)
    count = 0
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            count += 1
            cell["execution_count"] = count
            cell["outputs"] = next(cells)
            for o in cell["outputs"]:
                if o["output_type"] == "execute_result":
                    o["execution_count"] = count
    NOTEBOOK.write_text(json.dumps(nb, indent=1) + "\n")
    print(f"wrote {NOTEBOOK} ({count} code cells)")


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit(__doc__)
    write()
