"""Output files that are never half-written, the JSON documents jaxpen writes, and
the diagnosis of a CSV header that is not the one expected."""

import csv
import json
import math
import os
import re
import stat
import tempfile
from contextlib import contextmanager, suppress
from pathlib import Path


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_open(path, mode="w", **kwargs):
    """Open a temporary file beside `path` for writing (mode "w" or "wb", kwargs as
    for `open`). When the block ends normally the file is flushed to disk and renamed
    onto `path` in one step (os.replace); when it raises (a full disk, Ctrl-C), the
    temporary file is removed and `path`, new or old, is left as it was."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it private; an output is not
        with os.fdopen(fd, mode, **kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        with suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(e, OSError) and e.filename is None:  # a failed write (a full disk): name the file
            raise OSError(e.errno, e.strerror or str(e), str(path)) from e
        raise


MAX_INPUT_BYTES = 1 << 30  # 1 GiB, some 12 million drops of CSV; JAXPEN_MAX_INPUT_BYTES sets another
_SPECIAL = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
            (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def input_limit(limit=None):
    """The most bytes an input file may have: `limit`, else $JAXPEN_MAX_INPUT_BYTES,
    else MAX_INPUT_BYTES."""
    text = os.environ.get("JAXPEN_MAX_INPUT_BYTES") if limit is None else limit
    try:
        value = MAX_INPUT_BYTES if text is None else int(text)
    except ValueError:
        raise ValueError(f"JAXPEN_MAX_INPUT_BYTES = {text!r} must be a whole number of bytes") from None
    if value <= 0:
        raise ValueError(f"the input limit {value!r} must be a positive number of bytes")
    return value


def read_bounded(path, limit=None):
    """The bytes of the regular file at `path`, of at most `input_limit(limit)`
    bytes. OSError where it cannot be opened; ValueError (a sentence about the
    file, without its path) for a folder, a pipe, a device or a socket, refused
    before reading (a pipe would block, a device never end), and for a file over
    the limit, refused before reading it whole."""
    limit = input_limit(limit)
    st = os.stat(path)
    for test, kind in _SPECIAL:
        if test(st.st_mode):
            raise ValueError(f"is {kind}, not a regular file: jaxpen reads its inputs from files")
    too_big = (f"is larger than the input limit of {limit:,} bytes; set JAXPEN_MAX_INPUT_BYTES (a number of "
               "bytes) to raise it")
    if st.st_size > limit:
        raise ValueError(too_big)
    with open(path, "rb") as f:
        raw = f.read(limit + 1)  # bounded even where the size was not known (it grew, or a /proc file)
    if len(raw) > limit:
        raise ValueError(too_big)
    return raw


def write_text(path, text):
    """Write `text` (UTF-8) to `path` atomically."""
    with atomic_open(path, "w", encoding="utf-8") as f:
        f.write(text)


def write_csv(path, header, rows):
    """Write a CSV file atomically: the header (names), then each row (a sequence of
    str, or of floats written as the shortest text that reads back the same
    float64), quoted where a field needs it."""
    with atomic_open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(list(header))
        for row in rows:
            w.writerow([v if isinstance(v, str) else repr(float(v)) for v in row])


def json_safe(x):
    """x (nested dicts, lists, numbers) with every non-finite float as None: strict JSON."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


READERS = {}  # a JSON document's "format" -> the function reading it (a module registers its own)


def read_document(d, where):
    """The object a jaxpen JSON document `d` (a dict with a "format" entry) holds,
    read by its format's registered reader; ValueError naming `where` otherwise."""
    fmt = d.get("format") if isinstance(d, dict) else None
    if fmt not in READERS:
        raise ValueError(f"{where}: not a jaxpen document of formats {sorted(READERS)} (\"format\": {fmt!r})")
    return READERS[fmt](d, where)


def read_json(path, what):
    """The JSON value in the file at `path`; ValueError naming the path and `what`
    (e.g. "fit.json") when it cannot be read or parsed."""
    try:
        raw = read_bounded(path)
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e.strerror or e})") from None
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
    try:
        return json.loads(raw)
    except ValueError as e:
        raise ValueError(f"{path}: not a complete jaxpen {what} ({type(e).__name__}: {e})") from None


def check_header(d, fmt, version, older=()):
    """ValueError unless the document `d` is a dict of format `fmt` and layout
    `version` (or one of the `older` layouts it still reads)."""
    if not isinstance(d, dict) or d.get("format") != fmt:
        raise ValueError(f"no \"format\": \"{fmt}\" entry")
    if d.get("version") != version and d.get("version") not in older:
        raise ValueError(f"layout version {d.get('version')!r}, this jaxpen reads "
                         + " and ".join(map(str, (*older, version))))


_DELIMITERS = {",": "comma", ";": "semicolon", "\t": "tab", "|": "vertical bar", " ": "space"}
# A unit after a column name: "d[m]", "d [m]", "d (m)", or unit words after "_" or a
# space ("d_m", "rho_kg_m3", "omega rad/s"; not "delta_pred").
_UNIT_WORD = r"(?:mm|cm|um|m|kg|g|rad|s|rpm|m\^?3|cm\^?3|s\^?2|1)"
_UNIT_SUFFIX = re.compile(rf"\s*(?:\[[^\]]*\]|\([^)]*\))|[_\s]{_UNIT_WORD}(?:[_/.]{_UNIT_WORD})*")


def unit_named(name, known):
    """The column of `known` (names) that `name` stands for when it is that name
    followed by a unit ("d[m]" -> "d"); None otherwise."""
    if name in known:
        return None
    for c in sorted(known, key=len, reverse=True):  # "rho_g[kg/m^3]" is rho_g, not rho
        if name.lower().startswith(c) and _UNIT_SUFFIX.fullmatch(name[len(c):]):
            return c
    return None


def header_help(header, required, delimiter, units):
    """What a CSV reader's "missing required column" message adds: the header as
    read (with `delimiter`; None for columns given in memory) and, where they
    apply, hints: another delimiter that splits it into more of the `required`
    names, names that carry a unit. units: every known column name -> its SI unit
    ("1": dimensionless), which the hint quotes."""
    def shown(names):
        text = ", ".join(map(repr, names))
        return text if len(text) <= 300 else text[:297] + "..."

    def known(names):
        return sum(n in required or unit_named(n, units) in required for n in names)

    if delimiter is None:
        out = [f"The columns given are named {shown(header)}"]
    else:
        out = [f"Read as {_DELIMITERS[delimiter]}-delimited, the header has {len(header)} column(s): {shown(header)}"]
    names = header
    if delimiter is not None:
        line = delimiter.join(header)
        for d in _DELIMITERS:
            split = [n.strip() for n in (line.split() if d == " " else line.split(d))]
            if d != delimiter and known(split) > known(names):
                names = split
                out.append(f"it looks {_DELIMITERS[d]}-delimited ({d!r} splits it into {shown(split)}): save the "
                           f"file with {_DELIMITERS[delimiter]}s between the columns and '.' as the decimal point")
    named = {n: c for n in names if (c := unit_named(n, units)) and c not in names}
    if named:
        said = [f"{c} in {units[c]}" for c in dict.fromkeys(named.values()) if units[c] != "1"]
        out.append("names carry units (" + ", ".join(f"{n!r} is {c!r}" for n, c in named.items())
                   + "): name the columns without units; values are read in SI units"
                   + (f" ({', '.join(said)})" if said else ""))
    return "; ".join(out)
