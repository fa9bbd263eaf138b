"""The documentation's examples run as written and print what the pages say they print;
the command-line page matches the parsers.

Examples and their outputs
--------------------------
Every ```python block of README.md and docs/*.md that prints is followed, with only
blank lines between, by the output it prints, in a block opened by

    ```text title="Output"

(mkdocs-material draws it with the title "Output"; GitHub as a plain text block). The
comparison (`compare`):

- Numbers agree to the precision shown: a shown 0.0616 passes when the printed value,
  rounded half-even to the shown last digit (1e-4), is 0.0616 (so 0.06157899 passes
  and 0.06165001 fails); a shown 2.00e-08 fixes the digit of 1e-10, a shown 92 the
  units. Write as many digits as the reader needs, or print rounded values.
- The text between the numbers must be the same, up to whitespace (runs of it are one
  space; the spaces numpy puts inside brackets are ignored). `...` in a shown output
  stands for any text (as doctest's ELLIPSIS), e.g. a machine's path.
- A block that prints must state its output, and a stated output must be printed.

The blocks of one page run in order, in one fresh namespace (they share compiled
programs and variables), with a temporary folder as the working directory and
matplotlib on the Agg backend.

Two tiers. A real run of the pages takes minutes (compiling the README's fit and
posterior, the model comparison), and a stated output can only be checked against
something printed, so what each block printed is recorded in tests/docs_outputs.json,
with each block's code:

- fast (`test_outputs_match_the_record`): each page's stated outputs against the record.
  It runs nothing, and fails on any hand-changed number or word of a stated output
  (`test_a_changed_number_fails` proves it for every number of every page), and on an
  example whose code no longer is the recorded code (the record is stale).
- slow (`test_examples_print_what_the_pages_say`, marked `slow` for the pages in
  SLOW_PAGES; the cheap pages run in the fast tier as well): runs each page and compares
  what it prints with its stated outputs. Together with the fast test, that checks the
  record against a real run, to the digits the pages show.

When the library's output changes, rewrite the stated outputs and the record from real
runs (every page, or the ones named), and review the diff:

    python tests/test_docs.py --write-outputs [README.md docs/fitting.md ...]

A stated output that still has the printed text's shape keeps its digits, its `...` and
its layout: only its numbers change. Otherwise each printed line restates the next
stated line of its shape, and any other line is written as printed, this machine's
folders as `...`; the command names those blocks, to be reviewed (a timing, say, may
need its `...` back).

The command-line reference
--------------------------
docs/cli.md ends with the `--help` text of `jaxpen` and of each subcommand, as the
parsers print it at 100 columns. When the parsers change, regenerate that part with

    python tests/test_docs.py --write-cli
"""

import contextlib
import decimal
import difflib
import io
import json
import os
import re
import sys
import textwrap
import time
from dataclasses import dataclass
from decimal import Decimal
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
RECORD = ROOT / "tests" / "docs_outputs.json"
CLI_PAGE = ROOT / "docs" / "cli.md"
MARKER = "<!-- generated: do not edit below -->"
SUBCOMMANDS = ("fit", "sample", "compare", "predict", "design", "plan")
OUTPUT_INFO = 'text title="Output"'  # the info string of a stated output's fence
REGENERATE = "python tests/test_docs.py --write-outputs"

# The pages whose real run takes seconds, in the slow tier. Measured on a shared 2-core
# machine (load 3-5), each page alone in a fresh process: README 50 s, studies 44 s,
# posterior 42 s, fitting 34 s, getting-started 13 s; in one process, where they share
# compiled programs: 57, 32, 12, 22 and 2 s. The others run in the fast tier too: index
# 3.8 s (compiling the depth, which other tests compile as well), data 0.5 s.
SLOW_PAGES = {"README.md", "docs/getting-started.md", "docs/fitting.md", "docs/posterior.md", "docs/studies.md",
              "docs/dem.md"}

# a fence, possibly indented (in a list), up to the fence that closes it at the same indentation
_FENCE = re.compile(r"^(?P<indent>[ \t]*)```(?P<info>[^\n`]*)\n(?P<body>.*?)^(?P=indent)```[ \t]*$", re.M | re.S)


def _name(path):
    return Path(path).resolve().relative_to(ROOT).as_posix()


@dataclass
class Block:
    """A ```python block of a page and the output block stated after it (or None)."""
    line: int               # the line of the block's first code line, from 1
    code: str               # dedented
    shown: str | None       # the stated output, dedented, or None
    indent: str             # the fence's indentation
    end: int                # offset just past the python block's closing fence
    shown_span: tuple[int, int] | None  # offsets of the stated output's fence, opening to closing


def blocks_of(path, text=None):
    """The python blocks of a page, in order, each with the output block after it."""
    text = Path(path).read_text(encoding="utf-8") if text is None else text
    fences = list(_FENCE.finditer(text))
    blocks = []
    for i, m in enumerate(fences):
        info = m.group("info").strip()
        if info == OUTPUT_INFO:
            prev = fences[i - 1] if i else None
            if prev is None or not prev.group("info").strip().startswith("python") \
                    or text[prev.end():m.start()].strip():
                line = text.count("\n", 0, m.start()) + 1
                raise AssertionError(f"{_name(path)}:{line}: an output block must follow a ```python block, "
                                     "with only blank lines between")
            continue
        if not info.startswith("python"):
            continue
        nxt = fences[i + 1] if i + 1 < len(fences) else None
        shown = span = None
        if nxt is not None and nxt.group("info").strip() == OUTPUT_INFO and not text[m.end():nxt.start()].strip():
            shown = textwrap.dedent(nxt.group("body"))
            span = (nxt.start(), nxt.end())
        blocks.append(Block(line=text.count("\n", 0, m.start("body")) + 1, code=textwrap.dedent(m.group("body")),
                            shown=shown, indent=m.group("indent"), end=m.end(), shown_span=span))
    return blocks


def python_blocks(path):
    """[(line of the block's first code line, code)] of the ```python blocks of a file."""
    return [(b.line, b.code) for b in blocks_of(path)]


# only the pages with code are parametrized
EXAMPLE_PAGES = [p for p in PAGES if any(m.group("info").strip().startswith("python")
                                         for m in _FENCE.finditer(p.read_text(encoding="utf-8")))]


# ---- comparing a stated output with a printed one ----------------------------------

# A number: not part of a name (Kz0, fig4) and not glued to a longer number
_NUM = r"(?<![\w.])[-+]?(?:\d+(?:\.\d+)?|\.\d+)(?:[eE][-+]?\d+)?(?!\w|\.\d)"
_TOKEN = re.compile(rf"(?P<ellipsis>\.\.\.)|(?P<num>{_NUM})|(?P<space>\s+)|(?P<char>.)", re.S)
_NUM_RE = re.compile(_NUM)
_CTX = decimal.Context(prec=200)


def _tokens(shown):
    """The stated output as (kind, text) tokens: num, ellipsis, space or char."""
    toks = [(m.lastgroup, m.group()) for m in _TOKEN.finditer(shown.strip())]
    # the spaces numpy puts inside brackets, and any others beside a bracket, do not count
    out = []
    for i, (kind, tok) in enumerate(toks):
        if kind == "space":
            before = toks[i - 1][1] if i else ""
            after = toks[i + 1][1] if i + 1 < len(toks) else ""
            if before in ("[", "(", "{") or after in ("]", ")", "}"):
                kind = "bracket-space"
        out.append((kind, tok))
    return out


def _pattern(tokens):
    """A regex for printed text of the stated output's shape, capturing its numbers and `...`."""
    parts = [r"\s*"]
    for kind, tok in tokens:
        if kind == "num":
            parts.append(f"({_NUM})")
        elif kind == "ellipsis":
            parts.append("(.*?)")
        elif kind == "space":
            parts.append(r"\s+")
        elif kind == "bracket-space":
            parts.append(r"\s*")
        else:
            parts.append(re.escape(tok) + (r"\s*" if tok in "([{" else ""))
            if tok in ")]}":
                parts.insert(-1, r"\s*")
    parts.append(r"\s*")
    return re.compile("".join(parts), re.S)


def _place(shown_number):
    """The exponent of the last digit shown: 0.0616 -> -4, 2.00e-08 -> -10, 92 -> 0."""
    return Decimal(shown_number).as_tuple().exponent


def agrees(shown_number, printed_number):
    """Whether the printed number, rounded half-even to the last digit shown, is the shown one."""
    shown, printed = Decimal(shown_number), Decimal(printed_number)
    rounded = _CTX.quantize(printed, Decimal((0, (1,), _place(shown_number))))
    return _CTX.compare(rounded, shown) == 0


def _normalised(text):
    return "\n".join(" ".join(line.split()) for line in text.strip().splitlines())


def compare(shown, printed):
    """The differences between a stated output and the printed text, as messages ([] if none)."""
    tokens = _tokens(shown)
    m = _pattern(tokens).fullmatch(printed)
    if m is None:
        diff = difflib.unified_diff(_normalised(shown).splitlines(), _normalised(printed).splitlines(),
                                    "stated", "printed", lineterm="", n=1)
        return ["the printed text differs (whitespace normalised):\n" + "\n".join(list(diff)[:60])]
    problems = []
    shown_numbers = [tok for kind, tok in tokens if kind in ("num", "ellipsis")]
    for k, (tok, got) in enumerate(zip(shown_numbers, m.groups())):
        if tok != "..." and not agrees(tok, got):
            line = printed.count("\n", 0, m.start(k + 1)) + 1
            problems.append(f"output line {line}: stated {tok}, printed {got} "
                            f"({_like(tok, got)} at the digits stated)")
    return problems


def _like(shown_number, printed_number):
    """The printed number written as the shown one is: its digits and its style (never
    more digits than printed)."""
    a = Decimal(printed_number)
    m = re.fullmatch(r"([-+]?)(\d*)(?:\.(\d*))?(?:([eE])([-+]?)(\d+))?", shown_number)
    plus, _, frac, e, esign, edigits = m.groups()
    if e:  # scientific: the same number of mantissa digits
        k = min(len(frac or ""), len(a.as_tuple().digits) - 1)
        mant, exp = f"{a:.{k}e}".split("e")
        exp = int(exp)
        sign = "-" if exp < 0 else ("+" if esign else "")
        text = f"{mant}{e}{sign}{abs(exp):0{len(edigits)}d}"
    elif frac is not None:  # fixed: the same number of significant digits (of decimals, for a shown 0)
        shown = Decimal(shown_number)
        if shown == 0 or a == 0:
            k = len(frac)
        else:
            k = max(0, len(shown.as_tuple().digits) - 1 - a.adjusted())
        k = min(k, max(0, -a.as_tuple().exponent))
        text = format(_CTX.quantize(a, Decimal((0, (1,), -k))), "f")
    else:
        text = format(_CTX.quantize(a, Decimal(1)), "f")
    if plus == "+" and not text.startswith("-"):
        text = "+" + text
    return text


def _restated(shown, printed):
    """The stated text with its numbers replaced by the printed ones, at the digits
    shown, if the printed text has its shape; else None."""
    m = _pattern(_tokens(shown)).fullmatch(printed)
    if m is None:
        return None
    groups = iter(m.groups())
    pieces = []
    for m_tok in _TOKEN.finditer(shown):
        kind, tok = m_tok.lastgroup, m_tok.group()
        if kind == "num":
            pieces.append(_like(tok, next(groups)))
        else:
            if kind == "ellipsis":
                next(groups)
            pieces.append(tok)
    return "".join(pieces)


def restate(shown, printed):
    """The stated output rewritten for the printed text. Where the whole of it still has
    the printed text's shape, its numbers are replaced by the printed ones at the digits
    shown (its `...` and layout stay); else line by line, each printed line restating the
    next stated line that has its shape, or else written as printed. Returns (text, how):
    how is "kept", "partly" or "replaced" (nothing stated matched)."""
    if shown is None:
        return printed, "replaced"
    whole = _restated(shown, printed)
    if whole is not None:
        return whole, "kept"
    stated = shown.strip("\n").split("\n")
    lines, at, matched = [], 0, 0
    for line in printed.rstrip("\n").split("\n"):
        for j in range(at, len(stated)):
            new = _restated(stated[j], line)
            if new is not None:
                lines.append(new)
                at, matched = j + 1, matched + 1
                break
        else:
            lines.append(line)
    return "\n".join(lines) + "\n", ("partly" if matched else "replaced")


def _portable(text, *folders):
    """Printed text with this machine's folders (the repository's, the installed
    package's, the working directory) written as `...`."""
    import jaxpen

    for folder in sorted({str(ROOT), str(Path(jaxpen.__file__).resolve().parent.parent), *map(str, folders)},
                         key=len, reverse=True):
        text = text.replace(folder, "...")
    return text


# ---- running a page ----------------------------------------------------------------


def run_page(path, workdir):
    """Run a page's python blocks in order in one namespace, in `workdir`; returns
    ([what each block printed], seconds)."""
    import matplotlib

    matplotlib.use("Agg")
    old_cwd, old_backend = os.getcwd(), os.environ.get("MPLBACKEND")
    os.environ["MPLBACKEND"] = "Agg"
    os.chdir(workdir)
    namespace = {"__name__": f"docs_{Path(path).stem}"}
    printed = []
    t0 = time.perf_counter()
    try:
        for block in blocks_of(path):
            out = io.StringIO()
            with contextlib.redirect_stdout(out):
                # padded with blank lines, so that a traceback names the line of the Markdown file
                exec(compile("\n" * (block.line - 1) + block.code, str(path), "exec"), namespace)
            printed.append(out.getvalue())
    finally:
        os.chdir(old_cwd)
        if old_backend is None:
            os.environ.pop("MPLBACKEND", None)
        else:
            os.environ["MPLBACKEND"] = old_backend
        import matplotlib.pyplot as plt

        plt.close("all")
    return printed, time.perf_counter() - t0


def check_page(path, printed, source="printed", text=None):
    """Fails, naming every difference, where a page's stated outputs (of the file, or of
    `text`) disagree with what its blocks printed."""
    blocks = blocks_of(path, text)
    assert len(blocks) == len(printed), (len(blocks), len(printed))
    problems = []
    for block, out in zip(blocks, printed):
        where = f"{_name(path)}:{block.line}"
        if block.shown is None and out.strip():
            problems.append(f"{where}: the block prints but states no output (add a ```{OUTPUT_INFO} block "
                            f"after it):\n{textwrap.indent(out.rstrip(), '    ')}")
        elif block.shown is not None and not out.strip():
            problems.append(f"{where}: the block states an output but prints nothing")
        elif block.shown is not None:
            problems += [f"{where}: {p}" for p in compare(block.shown, out)]
    if problems:
        raise AssertionError(f"{_name(path)}: the stated outputs disagree with the {source} ones; if the "
                             f"library's output changed, rewrite them with\n    {REGENERATE} {_name(path)}\n"
                             + "\n".join(problems))


def load_record():
    if not RECORD.exists():
        return {}
    return json.loads(RECORD.read_text(encoding="utf-8"))


def recorded_outputs(path, record=None, text=None):
    """What each block of the page (of the file, or of `text`) printed in the recorded
    run; fails if the record is missing or was made from other code."""
    record = load_record() if record is None else record
    name = _name(path)
    if name not in record:
        raise AssertionError(f"{name} has no record in {_name(RECORD)}; run\n    {REGENERATE} {name}")
    entries = record[name]["blocks"]
    blocks = blocks_of(path, text)
    codes = ["\n".join(e["code"]) for e in entries]
    if codes != [b.code.rstrip("\n") for b in blocks]:
        changed = next((b.line for b, c in zip(blocks, [*codes, None]) if b.code.rstrip("\n") != c), "the end")
        raise AssertionError(f"{name}: its code changed since {_name(RECORD)} was written (first at line {changed}); "
                             f"rewrite the outputs and the record with\n    {REGENERATE} {name}")
    return ["".join(line + "\n" for line in e["printed"]) for e in entries]


def _ids(p):
    return _name(p)


@pytest.mark.parametrize("path", EXAMPLE_PAGES, ids=_ids)
def test_outputs_match_the_record(path):
    check_page(path, recorded_outputs(path), source=f"recorded ({_name(RECORD)})")


def _numbers_of(shown):
    return [m for m in _TOKEN.finditer(shown) if m.lastgroup == "num"]


def _mutated(number):
    """The number with its last digit changed (9 -> 8, any other d -> d + 1)."""
    i = max(i for i, c in enumerate(number) if c.isdigit() and not re.search(r"[eE]", number[:i]))
    d = int(number[i])
    return number[:i] + str(d - 1 if d == 9 else d + 1) + number[i + 1:]


def test_a_changed_number_fails():
    """Every number of every stated output is checked: changing its last digit (in memory)
    makes the fast tier's comparison fail, and so does changing a word."""
    record = load_record()
    counted = 0
    for path in EXAMPLE_PAGES:
        for block, printed in zip(blocks_of(path), recorded_outputs(path, record)):
            if block.shown is None:
                continue
            assert compare(block.shown, printed) == [], f"{_name(path)}:{block.line} disagrees with the record"
            for m in _numbers_of(block.shown):
                changed = block.shown[:m.start()] + _mutated(m.group()) + block.shown[m.end():]
                assert compare(changed, printed), (f"{_name(path)}:{block.line}: {m.group()} changed to "
                                                   f"{_mutated(m.group())} still passes")
                counted += 1
            words = re.search(r"[A-Za-z]{3,}", block.shown)
            if words:
                changed = block.shown[:words.start()] + words.group().upper() + "X" + block.shown[words.end():]
                assert compare(changed, printed), f"{_name(path)}:{block.line}: a changed word still passes"
    assert counted >= 50, counted  # the pages state many numbers; a parser that found none would pass vacuously


def test_a_changed_number_in_a_page_fails_the_fast_tier():
    """A page's text with one stated digit changed (in memory) fails the fast tier's check."""
    path = ROOT / "docs" / "getting-started.md"
    text = path.read_text(encoding="utf-8")
    block = next(b for b in blocks_of(path, text) if b.shown is not None and _numbers_of(b.shown))
    body_at = text.index("\n", block.shown_span[0]) + 1
    m = _NUM_RE.search(text, body_at)
    edited = text[:m.start()] + _mutated(m.group()) + text[m.end():]
    check_page(path, recorded_outputs(path, text=text), text=text)  # as it is: passes
    with pytest.raises(AssertionError, match=f"stated {re.escape(_mutated(m.group()))}, printed"):
        check_page(path, recorded_outputs(path, text=edited), text=edited)


@pytest.mark.parametrize(("shown", "printed", "ok"), [
    ("0.0616 m", "0.06157899012 m", True),
    ("0.0616 m", "0.06165001 m", False),
    ("0.0616 m", "0.0615 m", False),
    ("0.06160 m", "0.0616 m", True),
    ("2.00e-08", "1.996e-08", True),
    ("2.00e-08", "2.01e-08", False),
    ("92 drops", "92 drops", True),
    ("92 drops", "93 drops", False),
    ("[0.0289 0.0521]", "[0.02889786 0.05213337]", True),
    ("[ 0.1 -0.2]", "[0.1 -0.2]", True),
    ("[False False  True]", "[False False True]", True),
    ("[False True]", "[False False]", False),
    ("(5, 3)", "(5, 3)\n", True),
    ("Kz0[dem] 21.25", "Kz0[dem] 21.254", True),
    ("Kz0[dem] 21.25", "Kz1[dem] 21.254", False),
    ("fit of .../x.csv\n  92", "fit of /a/b/x.csv\n  92", True),
    ("one line", "one line\nand another", False),
    ("+1.000 -0.879", "+1.000 -0.879", True),
    ("-0.879", "+0.879", False),
])
def test_compare(shown, printed, ok):
    assert (compare(shown, printed) == []) is ok


def test_restate_keeps_the_digits_and_the_shape():
    assert restate("depth 0.0616 m, 2.00e-08, +0.81, 92 drops, path .../x", "depth 0.0617312 m, 3.14159e-09, "
                   "0.8149, 93 drops, path /a/x") == ("depth 0.0617 m, 3.14e-09, +0.81, 93 drops, path .../x", "kept")
    assert restate("depth 0.0616 m", "height 0.1 m\n") == ("height 0.1 m\n", "replaced")
    # a changed line is written as printed; the lines around it keep their digits and `...`
    assert restate("fit of .../x.csv\n  C 0.046\n  a warning\n  took ... s",
                   "fit of /a/x.csv\n  C 0.04712\n  another warning\n  took 3.2 s\n") == (
        "fit of .../x.csv\n  C 0.047\n  another warning\n  took ... s\n", "partly")
    assert _like("0.0616", "0.001234") == "0.00123" and _like("21.254", "9.987654") == "9.9877"
    assert _like("2.00e-08", "1.2345e-10") == "1.23e-10" and _like("+0.81", "-0.8149") == "-0.81"
    assert _like("0.073026", "0.07286") == "0.07286" and _like("2.00e-08", "2e-08") == "2e-08"  # no padding


@pytest.mark.parametrize("path", [pytest.param(p, marks=pytest.mark.slow) if _name(p) in SLOW_PAGES else p
                                  for p in EXAMPLE_PAGES], ids=_ids)
def test_examples_print_what_the_pages_say(path, tmp_path):
    printed, _ = run_page(path, tmp_path)
    check_page(path, printed)


# ---- rewriting the stated outputs from real runs -----------------------------------


def write_outputs(names=()):
    """Run the pages (all with python blocks, or those named), rewrite their stated
    outputs and their entries of the record. Returns {page: seconds}."""
    import tempfile

    pages = [ROOT / n for n in names] if names else EXAMPLE_PAGES
    record = load_record()
    seconds = {}
    for path in pages:
        name = _name(path)
        with tempfile.TemporaryDirectory() as tmp:
            printed, seconds[name] = run_page(path, tmp)
            printed = [_portable(out, tmp, Path(tmp).resolve()) for out in printed]
        text = path.read_text(encoding="utf-8")
        blocks = blocks_of(path, text)
        for block, out in reversed(list(zip(blocks, printed))):
            if not out.strip():
                if block.shown_span is not None:  # it prints nothing now: the stated output goes
                    text = text[:block.end] + text[block.shown_span[1]:]
                continue
            new, how = restate(block.shown, out)
            if how != "kept":
                print(f"{name}:{block.line}: stated output {'partly ' if how == 'partly' else ''}replaced by the "
                      "printed text; review it")
            body = textwrap.indent(new.rstrip("\n") + "\n", block.indent, lambda line: line.strip() != "")
            fence = f"{block.indent}```{OUTPUT_INFO}\n{body}{block.indent}```"
            if block.shown_span is None:
                text = text[:block.end] + "\n\n" + fence + text[block.end:]
            else:
                a, b = block.shown_span
                text = text[:a] + fence + text[b:]
        path.write_text(text, encoding="utf-8")
        record[name] = {"blocks": [{"code": b.code.rstrip("\n").split("\n"), "printed": out.splitlines()}
                                   for b, out in zip(blocks, printed)]}
        print(f"{name}: {seconds[name]:.1f} s")
    record = {k: record[k] for k in sorted(record) if (ROOT / k).exists()}
    RECORD.write_text(json.dumps(record, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    print(f"wrote {_name(RECORD)}")
    return seconds


# ---- the command-line reference ----------------------------------------------------


_HELP_ENV = {"COLUMNS": "100", "NO_COLOR": "1", "PYTHON_COLORS": "0"}  # stable wrapping, no colour codes


def help_text(args):
    """What `jaxpen <args> --help` prints, at 100 columns."""
    from jaxpen._cli.main import main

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
        diff = "".join(list(difflib.unified_diff(generated.splitlines(True), expected.splitlines(True),
                                                 "docs/cli.md", "the parsers' --help"))[:60])
        raise AssertionError("docs/cli.md is not in step with the command line's parsers; regenerate it with\n"
                             "    python tests/test_docs.py --write-cli\n" + diff)


USAGE = """usage: python tests/test_docs.py --write-cli
       python tests/test_docs.py --write-outputs [PAGE ...]
  --write-cli      rewrites the generated part of docs/cli.md from the parsers
  --write-outputs  runs the pages' examples (all, or the PAGEs named, e.g. README.md docs/fitting.md)
                   and rewrites their stated outputs and tests/docs_outputs.json"""

if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))  # this tree's jaxpen
    if sys.argv[1:] == ["--write-cli"]:
        write_cli()
        print(f"wrote {CLI_PAGE}")
    elif sys.argv[1:2] == ["--write-outputs"]:
        from jaxpen._runtime.xla import with_fast_compile  # as tests/conftest.py sets it for the tests

        os.environ["XLA_FLAGS"] = with_fast_compile(os.environ.get("XLA_FLAGS", ""))
        os.environ["JAXPEN_EXPORT_CACHE"] = "0"
        write_outputs(sys.argv[2:])
    else:
        sys.exit(USAGE)
