"""Output files that are never half-written, and the JSON documents jaxpen writes."""

import csv
import json
import math
import os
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
    except BaseException:
        with suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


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
        with open(path) as f:
            return json.load(f)
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e.strerror or e})") from None
    except ValueError as e:
        raise ValueError(f"{path}: not a complete jaxpen {what} ({type(e).__name__}: {e})") from None


def check_header(d, fmt, version):
    """ValueError unless the document `d` is a dict of format `fmt` and layout `version`."""
    if not isinstance(d, dict) or d.get("format") != fmt:
        raise ValueError(f"no \"format\": \"{fmt}\" entry")
    if d.get("version") != version:
        raise ValueError(f"layout version {d.get('version')!r}, this jaxpen reads {version}")
