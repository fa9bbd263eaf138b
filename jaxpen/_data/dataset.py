"""Drop data sets as CSV: loading with validation, configuration ids, writing predictions.

One row per drop, SI units, a header row. Required columns:

    d      sphere diameter [m]            rho    sphere density [kg/m^3]
    rho_g  grain density [kg/m^3]         phi    packing fraction [1]
    h      drop height [m]                omega  spin relative to the bed [rad/s]
    delta  measured final depth [m]

Optional: ``group`` (text label, default "all"), ``sigma`` (depth uncertainty [m];
absent means equal weights), ``g`` (gravity [m/s^2], default 9.81). Any other column
is kept as text and written back by `write_predictions`.

`load_csv` reads a file, `Dataset.from_columns` takes columns in memory (a dict of
arrays, a DataFrame), both with the same checks, and both warn (`UnitWarning`) of
values valid but outside the plausible SI ranges of `PLAUSIBLE` (the table is in
`jaxpen._data.plausible`; a column in mm, cm, g/cm^3 or rpm, or two columns swapped),
keeping the messages in `Dataset.warnings`. `load_example` loads the shipped data.

numpy and the standard library only: loading a file never imports a solver.
"""

import atexit
import contextlib
import csv
import functools
import importlib.resources
import io
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from os import PathLike
from typing import TYPE_CHECKING

import numpy as np

from .._files.io import header_help, read_bounded, write_csv
from .plausible import PLAUSIBLE, SI_UNITS, UNITS, Plausible, plausibility  # noqa: F401 (the table, here too)
from .values import DataError, _checked_rows, _parsed, _show, _stripped_labels, _where, checked_columns

if TYPE_CHECKING:  # the annotation only: a loaded file imports no solver code
    from .._physics.spin import SpinLaw

REQUIRED = ("d", "rho", "rho_g", "phi", "h", "omega", "delta")
OPTIONAL_NUMERIC = ("sigma", "g")
DEFAULT_G = 9.81  # m/s^2
DEFAULT_GROUP = "all"


class UnitWarning(UserWarning):
    """Values outside the plausible SI ranges of `PLAUSIBLE`: most likely given in
    another unit (mm, cm, g/cm^3, rpm), which the message names when one fixes the
    whole column, or in another column's place, which it names when exchanging the
    two makes both plausible. The messages are also kept on the `Dataset` (`warnings`) and in
    the `FitResult` of a fit of it."""


def _required(measured):
    return REQUIRED if measured else tuple(c for c in REQUIRED if c != "delta")


@dataclass(frozen=True)
class Dataset:
    """A validated data set (see module docstring for columns and units).

    path: file it came from, or the name given to `from_columns`. columns: float64
    arrays ``d, rho, rho_g, phi, h, omega, delta, g`` and ``sigma`` (None when there
    is no sigma column; ``delta`` None when absent and not required). group: str
    array of labels. extra: non-standard columns as text, in header order.
    header: column names in file (or mapping) order. lines: the number naming each
    row in messages: its file line (header = line 1) for a file, its index (from 0)
    in the columns given to `from_columns`; `row_label` gives it in words. text:
    every column as read (text), so rows can be written back unchanged; None for a
    Dataset built from columns or by hand. row_kind: "line" or "index", which of the
    two `lines` holds. warnings: the `UnitWarning` messages of its values outside
    the plausible SI ranges (`PLAUSIBLE`), as they were warned when it was read;
    `fit` and `fit_stepwise` carry them into `FitResult.warnings`. A subset keeps
    those of the data it came from.
    """

    path: str
    columns: dict
    group: np.ndarray
    extra: dict
    header: list
    lines: np.ndarray
    text: dict | None = field(default=None, repr=False)
    row_kind: str = "line"
    warnings: tuple[str, ...] = ()

    @classmethod
    def from_columns(cls, mapping: Mapping, *, name: str = "<columns>", measured: bool = True) -> "Dataset":
        """A validated Dataset from in-memory columns, with the checks of `load_csv`.

        mapping: column name -> 1-d array-like with one value per drop, columns and
        SI units as in the module docstring (a dict of lists or numpy arrays; a pandas
        DataFrame works through its ``keys()`` and ``[name]``). Rows keep their order
        and none is dropped. Numeric values may be ints, floats or numpy integer and
        float scalars; text is parsed as a CSV field is (so numbers held as text
        work); a boolean is refused rather than read as 0 or 1. ``group`` labels must
        be text; any other column is kept as text (``str`` of each value).

        name: what messages call the data. measured: as for `load_csv`.

        Raises `DataError` naming `name`, the row index (from 0) and the column, e.g.
        "<columns>, index 3, column 'h': -0.1 is not >= 0", for what `load_csv`
        refuses and for columns of unequal length or not 1-d. `text` is None (so
        `write_predictions` writes the parsed values) and `lines` holds the indices.
        """
        if not callable(getattr(mapping, "keys", None)):
            raise TypeError(f"from_columns: expected a mapping of column name -> values, got {type(mapping).__name__}")
        keys = list(mapping.keys())
        for k in keys:
            if not isinstance(k, str):
                raise DataError(f"{_where(name)}: column name {k!r} is not text")
        header = _check_header(name, None, keys, _required(measured))
        cols = []
        for key, c in zip(keys, header, strict=True):
            v = mapping[key]
            a = np.asarray(v, dtype=object)  # object: bools and text stay as given, to be checked
            if a.ndim != 1:
                raise DataError(f"{_where(name, column=c)}: expected a 1-d column of values, "
                                f"got {type(v).__name__} of shape {a.shape}")
            cols.append(a)
        n = len(cols[0])  # there is a first column: the required ones were checked
        for c, a in zip(header, cols, strict=True):
            if len(a) != n:
                raise DataError(f"{_where(name, f'index {min(n, len(a))}', c)}: "
                                f"{len(a)} values, column {header[0]!r} has {n}")
        if n == 0:
            raise DataError(f"{_where(name)}: no rows (the columns are empty)")
        return _dataset(name, header, dict(zip(header, cols, strict=True)), range(n), "index", text=None,
                        numbers=_numeric_arrays(mapping, keys, header))

    @property
    def n(self):
        """Number of drops (rows)."""
        return int(self.lines.shape[0])

    def row_label(self, i):
        """How messages name row i (0-based position in this Dataset): "line N" (its
        file line) for a file, "index N" (its index in the columns given to
        `from_columns`) otherwise. A subset keeps the labels of the original rows."""
        return f"{self.row_kind} {self.lines[i]}"

    def subset(self, mask):
        """The rows selected by a boolean mask or an index array, order kept."""
        idx = np.arange(self.n)[np.asarray(mask)]

        def take(v):
            return None if v is None else _frozen(np.asarray(v)[idx])

        def pick(lst):
            return [lst[i] for i in idx]

        return replace(
            self,
            columns={k: take(v) for k, v in self.columns.items()},
            group=take(self.group),
            extra={k: pick(v) for k, v in self.extra.items()},
            header=list(self.header),
            lines=take(self.lines),
            text=None if self.text is None else {k: pick(v) for k, v in self.text.items()},
        )

    def to_dict(self):
        """The Dataset as JSON types (for fit.json); `from_dict` reads it back."""
        return {"path": self.path, "header": list(self.header), "row_kind": self.row_kind,
                "warnings": list(self.warnings),
                "lines": self.lines.tolist(), "group": self.group.tolist(), "extra": self.extra, "text": self.text,
                "columns": {k: None if v is None else v.tolist() for k, v in self.columns.items()}}

    @classmethod
    def from_dict(cls, d):
        """The Dataset `to_dict` wrote (one written before `warnings` existed has none)."""

        def col(v):
            return None if v is None else _frozen(np.asarray(v, dtype=np.float64))

        return cls(path=str(d["path"]), columns={k: col(v) for k, v in d["columns"].items()},
                   group=_frozen(np.asarray(d["group"], dtype=str)), extra=dict(d["extra"]),
                   header=list(d["header"]), lines=_frozen(np.asarray(d["lines"], dtype=int)),
                   text=d["text"], row_kind=str(d["row_kind"]), warnings=tuple(map(str, d.get("warnings", ()))))


def _frozen(a):
    a.flags.writeable = False  # a frozen Dataset should not change under a caller
    return a


def _read_text(path):
    """The text of the file at path (UTF-8, a byte-order mark dropped)."""
    try:
        raw = read_bounded(path)
    except (OSError, ValueError) as e:  # ValueError: not a regular file, or over the input limit
        why = f"cannot read file ({e.strerror or e})" if isinstance(e, OSError) else str(e)
        raise DataError(f"{_where(path)}: {why}") from None
    try:
        text = raw.decode("utf-8-sig")  # -sig: spreadsheet exports often start with a byte-order mark
    except UnicodeDecodeError as e:
        pos = e.start + (3 if raw.startswith(b"\xef\xbb\xbf") else 0)  # -sig counts after the mark
        head = raw[:pos]
        line = head.replace(b"\r\n", b"\n").replace(b"\r", b"\n").count(b"\n") + 1  # CR, LF or CRLF ends
        line_start = max(head.rfind(b"\n"), head.rfind(b"\r")) + 1
        raise DataError(f"{_where(path, f'line {line}')}: byte {raw[pos]:#04x} (byte "
                        f"{pos - line_start + 1} of the line) is not UTF-8; save the file as UTF-8") from None
    return text


def _plain_columns(text):
    """(header fields, [each column's fields' text]) of a CSV text whose fields the
    csv module would read as plain splitting does, row i of the columns on line
    i + 2 (blank rows included, which the csv path skips): no quote or NUL
    character, lines ended by LF or CRLF, each with the header's number of commas,
    and a data row. None otherwise. Checked on the bytes with numpy (linear, and
    fast at 10^6 rows): the commas and line ends in order, every line's end
    follows k commas."""
    if '"' in text or "\0" in text:
        return None
    if "\r" in text:
        text = text.replace("\r\n", "\n")
        if "\r" in text:
            return None
    text = text[:-1] if text.endswith("\n") else text
    b = np.frombuffer(text.encode("utf-8"), np.uint8)  # ',' and LF never occur inside a multi-byte character
    seps = b[np.flatnonzero((b == 44) | (b == 10))]
    ends = np.flatnonzero(seps == 10)  # line j ends at the (j + 1)(k + 1)-th separator
    n, k = ends.size + 1, int(ends[0]) if ends.size else 0
    if k == 0 or seps.size != n * (k + 1) - 1 or np.any(ends != np.arange(1, n) * (k + 1) - 1):
        return None
    head, _, body = text.partition("\n")
    flat = body.replace("\n", ",").split(",")
    return head.split(","), [flat[j::k + 1] for j in range(k + 1)]


def _csv_rows(path, text):
    """Header and (line number, fields) of each non-blank data row of a CSV text."""
    # strict: a quote that opens a field and is never closed is an error, not a
    # field that silently swallows every later row
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    start = 1
    try:
        try:
            header = next(reader)
        except StopIteration:
            raise DataError(f"{_where(path)}: empty file (no header row)") from None
        rows, start = [], reader.line_num + 1
        for fields in reader:
            if any(s.strip() for s in fields):
                rows.append((start, fields))
            start = reader.line_num + 1  # a quoted field may span lines
    except csv.Error as e:
        hint = ": a quote opened in this row is never closed" if "end of data" in str(e) else ""
        raise DataError(f"{_where(path, f'line {start}')}: not readable as CSV ({e}){hint}") from None
    return header, rows


def _check_header(source, row, header, required, delimiter=None):
    """Column names stripped; refuses unnamed, duplicate and missing required ones.
    row: how messages name the header ("line 1" in a file, None for columns);
    delimiter: the file's (None for columns), for `jaxpen._files.io.header_help`."""
    header = [name.strip() for name in header]
    for i, name in enumerate(header):
        if name == "":
            raise DataError(f"{_where(source, row)}: column {i + 1} has no name")
        if name in header[:i]:
            raise DataError(f"{_where(source, row, name)}: duplicate column name")
    missing = [c for c in required if c not in header]
    if missing:
        raise DataError(
            f"{_where(source, row)}: missing required column(s) {', '.join(map(repr, missing))}"
            f" (required: {', '.join(required)}). {header_help(header, required, delimiter, _UNITS)}"
        )
    return header


_KNOWN = set(REQUIRED) | set(OPTIONAL_NUMERIC) | {"group"}
_UNITS = {**SI_UNITS, "g": "m/s^2", "group": "1"}  # every known column's SI unit ("1": none), for `header_help`


def _numeric_arrays(mapping, keys, header):
    """{column: float64 array} of the numeric columns when every one was given as an
    array of numpy's int or float kinds (never a list: numpy reads a True among
    floats as 1.0) and passes every check of `_number` and the h = 0 spin check;
    else None, and each row is read on its own, so that a message names the first
    bad row. (At 10^5 rows that loop takes seconds.)"""
    out = {}
    for key, c in zip(keys, header, strict=True):
        if c in REQUIRED or c in OPTIONAL_NUMERIC:
            v = mapping[key]
            if getattr(getattr(v, "dtype", None), "kind", None) not in ("f", "i", "u"):
                return None
            out[c] = np.asarray(v).astype(np.float64)
    return checked_columns(out)


def _dataset(source, header, cols, labels, row_kind, text, numbers=None):
    """Validate columns into a Dataset: the checks of each value shared by
    `load_csv` and `Dataset.from_columns`. cols: {column: sequence of raw values
    (CSV text or numbers), one per row}, at least one row. labels: the number
    naming each row in messages, after row_kind ("line" or "index"). text: for
    `Dataset.text`. numbers: the numeric columns, checked (`_numeric_arrays`), or
    None. Whole columns are checked at once; where one fails, the rows are read
    one by one, so that the message names the first bad value."""
    numeric = [c for c in header if c in REQUIRED or c in OPTIONAL_NUMERIC]
    values = numbers if numbers is not None else _parsed(cols, numeric)
    groups = _stripped_labels(cols["group"]) if "group" in cols else []
    if values is None or groups is None:
        values, groups = _checked_rows(source, cols, labels, row_kind, numeric)
    extra = {c: [v if isinstance(v, str) else str(v) for v in cols[c]] for c in header if c not in _KNOWN}

    lines = np.asarray(labels, dtype=int)
    n = len(lines)
    columns = {c: np.asarray(values[c], dtype=np.float64) for c in numeric}
    columns.setdefault("g", np.full(n, DEFAULT_G))
    columns.setdefault("sigma", None)
    columns.setdefault("delta", None)
    notes = []
    for c, i, what in plausibility(columns, n):
        notes.append(f"{_where(source, f'{row_kind} {lines[i]}', c)}: {_show(cols[c][i])} {what}")
        warnings.warn(notes[-1], UnitWarning, stacklevel=3)  # stacklevel: the caller of load_csv or from_columns

    return Dataset(
        path=source,
        columns={k: None if v is None else _frozen(v) for k, v in columns.items()},
        group=_frozen(np.asarray(groups if groups else [DEFAULT_GROUP] * n, dtype=str)),
        extra=extra,
        header=header,
        lines=_frozen(lines),
        text=text,
        row_kind=row_kind,
        warnings=tuple(notes),
    )


def load_csv(path: str | PathLike, *, spin_law: "str | SpinLaw | None" = "linear", measured: bool = True) -> Dataset:
    """Load and validate a drop data set; returns a `Dataset`.

    Raises `DataError` (file, line, column in the message) for a missing or
    unreadable file, an empty file or a header without rows, missing required or
    duplicate columns, a row of the wrong length, a value that is empty, not a
    number or not finite, a value out of range (d, rho, rho_g, delta, sigma, g > 0;
    h >= 0; 0 < phi < 1), an empty group label, and a drop with h = 0 and omega != 0
    (nu = omega d / sqrt(2 g h) undefined, so no spin law applies). The file is read
    comma-delimited; a missing column's message shows the header read, and says
    when another delimiter (;, tab, |, space) splits it into the required names
    and which names carry a unit ("d[m]", "d (m)", "d_m"; values are SI).

    Warns `UnitWarning` at most once per column for values valid but outside the
    plausible SI ranges of `PLAUSIBLE` (d 0.2 mm to 0.5 m; rho, rho_g 50 to 25000
    kg/m^3; phi 0.3 to 0.74; h up to 10 m; delta 10 um to 1 m and 0.01 to 20 d;
    sigma 1e-4 to 1 delta; rim speed |omega| d / 2 up to 30 m/s; nu up to 30),
    naming the file, the first such row, the column, how many rows, and the units
    (cm, mm, g/cm^3, rpm) under which the whole column would be plausible, e.g.
    "data.csv, line 5, column 'h': 100 (21 of 103 rows above 10 m; plausible: h
    from 0 to 10 m); the whole column is plausible in cm or mm: give h in m", or the
    column it looks swapped with (one warning for both). Spins that are all round
    rad/s values written in rpm (19.0986 for 2 rad/s) warn too (`_data.plausible`). The
    messages are kept in `Dataset.warnings`, first in those of a fit of the data.

    measured: if False (for prediction), the ``delta`` column is optional; its
    entry in ``columns`` is then None when absent.

    spin_law: the law the data will be fitted with, a name or `SpinLaw`; only its
    existence is checked here. Whether |chi(nu)| < 1 holds depends on the law's
    parameters, so that is checked where they are known (prediction and fitting).
    """
    path = str(path)
    if spin_law is not None and not hasattr(spin_law, "chi"):
        from .._physics.spin import SPIN_LAWS  # deferred: the name check is the only use

        if spin_law not in SPIN_LAWS:
            raise ValueError(f"unknown spin_law {spin_law!r}; choose one of {sorted(SPIN_LAWS)}")

    text = _read_text(path)
    plain = _plain_columns(text)
    if plain is not None:  # one row per line from line 2 on
        try:
            header = _file_header(path, plain[0], measured)
            columns = dict(zip(header, plain[1], strict=True))
            return _dataset(path, header, columns, range(2, len(plain[1][0]) + 2), "line", columns)
        except DataError:
            pass  # read again by the csv module: it skips blank rows, and the message is its reading's
    header, rows = _csv_rows(path, text)
    header = _file_header(path, header, measured)
    if not rows:
        raise DataError(f"{_where(path)}: header but no data rows")
    for line, fields in rows:
        if len(fields) != len(header):
            raise DataError(f"{_where(path, f'line {line}')}: {len(fields)} fields, the header has {len(header)}")
    columns = {c: list(col) for c, col in zip(header, zip(*(f for _, f in rows)), strict=True)}
    return _dataset(path, header, columns, [line for line, _ in rows], "line", columns)


def _file_header(path, header, measured):
    """A file's header row, checked (`_check_header`)."""
    if not any(s.strip() for s in header):
        raise DataError(f"{_where(path, 'line 1')}: empty header row")
    return _check_header(path, "line 1", header, _required(measured), delimiter=",")


EXAMPLE_CSV = "spinning_sphere_reconstructed.csv"
# The example's DEM group has one drop height: its omega = 0 depth fixes one
# combination of Kv and Kz0 only, so Kv is held at the DEM calibration the paper
# quotes (Carvalho et al. 2023, Fig. 5 caption) and Kz0 is fitted.
EXAMPLE_FIXED = {"Kv[dem]": 0.68}
# temporary copies that as_file makes of a zipped package's file, removed at exit
_extracted = contextlib.ExitStack()
atexit.register(_extracted.close)


@functools.cache
def example_path():
    """Path (`pathlib.Path`) of the shipped example data set, a CSV in the format and
    SI units of the module docstring: drops reconstructed from the conditions and
    fitted laws of Carvalho et al., not measurements (see data/README.md in the
    repository). It ships inside the package (in a clone, jaxpen/ holds a link to
    data/), so an installed wheel has it too."""
    resource = importlib.resources.files("jaxpen") / EXAMPLE_CSV
    # as_file is the identity for a package on disk; for one in a zip it extracts
    # a copy, kept until exit so the returned path stays valid
    return _extracted.enter_context(importlib.resources.as_file(resource))


def load_example():
    """The shipped example data set (see `example_path`), loaded by `load_csv`."""
    return load_csv(example_path())


def configuration_keys(ds):
    """Integer id per row, equal for rows of one configuration: the same (d, rho,
    rho_g, phi, h, group), floats compared after rounding to 12 significant digits
    (so values that differ only by float noise match). Ids count from 0 in order of
    first appearance. omega (and delta) may differ within a configuration."""
    # per distinct value, not per row: 10^5 rows x 6 formatted strings take seconds
    key = np.unique(np.asarray(ds.group, dtype=str), return_inverse=True)[1].ravel()
    for k in ("d", "rho", "rho_g", "phi", "h"):
        values, inverse = np.unique(ds.columns[k], return_inverse=True)
        code = np.unique([f"{float(v):.11e}" for v in values], return_inverse=True)[1].ravel()[inverse.ravel()]
        key = np.unique(key * (int(code.max()) + 1) + code, return_inverse=True)[1].ravel()  # < n^2, then < n
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    rank = np.empty(first.size, dtype=int)
    rank[np.argsort(first, kind="stable")] = np.arange(first.size)  # ids in order of first appearance
    return rank[inverse.ravel()]


def write_predictions(path, ds, predicted, residual, extra_columns=None):
    """Write `ds` to CSV at `path` with predictions appended.

    Every row of `ds` in its order with all its columns in header order, values as
    read (text), then ``delta_pred`` [m] and ``residual`` (as given, e.g. delta -
    delta_pred [m]; None: no residual column, as for drops without a measured
    depth), then each of `extra_columns` (name -> array of length ds.n, e.g.
    ``delta_stderr`` [m]), in the dict's order. Raises ValueError for a new column
    already in `ds` or of the wrong length.
    """
    new = {"delta_pred": predicted, **({} if residual is None else {"residual": residual}), **(extra_columns or {})}
    for name, v in new.items():
        if name in ds.header:
            raise ValueError(f"write_predictions: column {name!r} is already in {ds.path}")
        if np.shape(v) != (ds.n,):
            raise ValueError(f"write_predictions: {name!r} has shape {np.shape(v)}, expected ({ds.n},)")
    new = {k: np.asarray(v, dtype=np.float64) for k, v in new.items()}
    text = ds.text
    if text is None:  # built by hand: write the parsed values
        text = {c: [repr(float(x)) for x in ds.columns[c]] for c in ds.header if ds.columns.get(c) is not None}
        text.update(ds.extra)
        if "group" in ds.header:
            text["group"] = [str(s) for s in ds.group]
    write_csv(path, list(ds.header) + list(new),
              ([text[c][i] for c in ds.header] + [v[i] for v in new.values()] for i in range(ds.n)))
