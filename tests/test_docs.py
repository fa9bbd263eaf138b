"""The documentation's code runs as written, and the command-line page matches the parsers.

- Every ```python block of README.md and docs/*.md runs: the blocks of one file in
  order, in one fresh namespace, with a temporary folder as the working directory
  (files they write land there) and matplotlib on the Agg backend. One test per file.
- docs/cli.md ends with the `--help` text of `jaxpen` and of each subcommand, as the
  parsers print it at 100 columns. When the parsers change, regenerate that part with

      python tests/test_docs.py --write-cli
"""

import contextlib
import io
import os
import re
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
CLI_PAGE = ROOT / "docs" / "cli.md"
MARKER = "<!-- generated: do not edit below -->"
SUBCOMMANDS = ("fit", "sample", "compare", "predict", "design", "plan")

# a fence that opens with ```python (possibly indented, in a list), up to the fence
# that closes it at the same indentation
_FENCE = re.compile(r"^(?P<indent>[ \t]*)```python[^\n]*\n(?P<code>.*?)^(?P=indent)```[ \t]*$", re.M | re.S)


def python_blocks(path):
    """[(line of the block's first code line, code)] of the ```python blocks of a file."""
    text = Path(path).read_text(encoding="utf-8")
    return [(text.count("\n", 0, m.start("code")) + 1, textwrap.dedent(m.group("code")))
            for m in _FENCE.finditer(text)]


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_python_blocks_run(path, tmp_path, monkeypatch):
    blocks = python_blocks(path)
    if not blocks:
        pytest.skip(f"{path.name} has no python blocks")
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": f"docs_{path.stem}"}
    for line, code in blocks:
        # padded with blank lines, so that a traceback names the line of the Markdown file
        exec(compile("\n" * (line - 1) + code, str(path), "exec"), namespace)


# ---- the command-line reference ----------------------------------------------------


_HELP_ENV = {"COLUMNS": "100", "NO_COLOR": "1", "PYTHON_COLORS": "0"}  # stable wrapping, no colour codes


def help_text(args):
    """What `jaxpen <args> --help` prints, at 100 columns."""
    from jaxpen._cli import main

    old = {k: os.environ.get(k) for k in _HELP_ENV}
    os.environ.update(_HELP_ENV)
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):
            try:
                main([*args, "--help"])
            except SystemExit as e:
                if e.code not in (0, None):
                    raise RuntimeError(f"jaxpen {' '.join(args)} --help exited with {e.code}") from None
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return out.getvalue().rstrip() + "\n"


def generated_cli():
    """The generated part of docs/cli.md: one section per command, its --help text."""
    parts = [MARKER, "", "## Options", "",
             "The `--help` text of each command, as `jaxpen ... --help` prints it.", ""]
    for args in [(), *((s,) for s in SUBCOMMANDS)]:
        name = " ".join(("jaxpen", *args))
        parts += [f"### `{name}`", "", "```text", help_text(args).rstrip("\n"), "```", ""]
    return "\n".join(parts)


def _split_cli_page():
    text = CLI_PAGE.read_text(encoding="utf-8")
    head, sep, tail = text.partition(MARKER)
    if not sep:
        raise AssertionError(f"{CLI_PAGE} has no line {MARKER!r}; add it after the page's introduction and run "
                             "`python tests/test_docs.py --write-cli`")
    return head, MARKER + tail


def write_cli():
    head, _ = _split_cli_page()
    CLI_PAGE.write_text(head + generated_cli(), encoding="utf-8")


def test_cli_page_matches_the_parsers():
    _, generated = _split_cli_page()
    expected = generated_cli()
    if generated != expected:
        import difflib

        diff = "".join(list(difflib.unified_diff(generated.splitlines(True), expected.splitlines(True),
                                                 "docs/cli.md", "the parsers' --help"))[:60])
        raise AssertionError("docs/cli.md is not in step with the command line's parsers; regenerate it with\n"
                             "    python tests/test_docs.py --write-cli\n" + diff)


if __name__ == "__main__":
    if sys.argv[1:] == ["--write-cli"]:
        sys.path.insert(0, str(ROOT))  # this tree's jaxpen
        write_cli()
        print(f"wrote {CLI_PAGE}")
    else:
        sys.exit("usage: python tests/test_docs.py --write-cli   (rewrites the generated part of docs/cli.md)")
