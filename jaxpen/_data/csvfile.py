"""CSV files of drops: `load_csv` reads and checks one into a `Dataset`,
`write_predictions` writes a Dataset back with predicted columns appended.

numpy and the standard library only: loading a file never imports a solver.
"""

import csv
import io
from collections.abc import Mapping
from os import PathLike
from typing import TYPE_CHECKING

import numpy as np

from .._files.io import read_bounded, write_csv
from .drops import Dataset, _check_header, _dataset, _required, numeric_columns
from .values import DataError, _where, checked_columns

if TYPE_CHECKING:  # the annotations only: a loaded file imports no solver code, nor numpy.typing
    from numpy.typing import ArrayLike

    from .._physics.spin import SpinLaw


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


class _Plain:
    """A CSV text whose fields the csv module would read as plain splitting does
    (`plain`): its header fields, and its body's fields read a column at a time,
    each line a row."""

    GATHER_MAX = 64  # the widest field (bytes) of a column cut out of the bytes

    def __init__(self, head, body, raw, seps, width):
        self.head, self.body, self.n, self._width = head, body, (seps.size + 1) // width, width
        self._raw, self._b, self._seps = raw, np.frombuffer(raw, np.uint8), seps

    def columns(self):
        """The text of every field, a list of str per column, by one split of the text."""
        flat = self.body.replace("\n", ",").split(",")
        return [flat[j::self._width] for j in range(self._width)]

    def column(self, j):
        """The text of each field of column j (a list of str, one per row), cut out of
        the bytes; None for a column with a field wider than GATHER_MAX bytes."""
        w, b, seps = self._width, self._b, self._seps
        # a field ends at a separator (the last line's last at the end) and starts after one (the first at 0)
        stop = seps[j::w] if j < w - 1 else np.append(seps[j::w], b.size)
        start = seps[j - 1::w] + 1 if j > 0 else np.append(0, seps[w - 1::w] + 1)
        size = int((stop - start).max())
        if size > self.GATHER_MAX:
            return None
        # each field's bytes, NUL-padded to one width: few distinct values (labels) are decoded once
        k = np.arange(max(size, 1))
        cut = np.where(k < (stop - start)[:, None], b[np.minimum(start[:, None] + k, b.size - 1)], 0)
        values, inverse = np.unique(cut.astype(np.uint8).view(f"S{max(size, 1)}").ravel(), return_inverse=True)
        return np.array([v.decode("utf-8") for v in values.tolist()], dtype=object)[inverse.ravel()].tolist()

    def numbers(self, idx):
        """The fields of columns idx as a float64 array (n, len(idx)), read by numpy's C
        reader where it reads every one of them (the numbers Python's float gives for
        each field stripped, as load_csv reads it: both strip the same whitespace and
        round by the same correctly rounded conversion); None where it refuses one
        (float may still read it: "1_0", digits of other scripts)."""
        try:
            return np.loadtxt(io.BytesIO(self._raw), delimiter=",", comments=None, usecols=idx,
                              dtype=np.float64, ndmin=2, encoding="utf-8")  # bytes: faster than a StringIO
        except ValueError:
            return None


def plain(text):
    """The `_Plain` view of a CSV text whose fields the csv module would read as
    plain splitting does, row i of the columns on line i + 2 (blank rows included,
    which the csv path skips): no quote or NUL character, lines ended by LF or
    CRLF, each with the header's number of commas, and a data row. None otherwise.
    Checked on the bytes with numpy (linear, and fast at 10^6 rows): the commas and
    line ends in order, every line's end follows k commas."""
    if '"' in text or "\0" in text:
        return None
    if "\r" in text:
        text = text.replace("\r\n", "\n")
        if "\r" in text:
            return None
    text = text[:-1] if text.endswith("\n") else text
    head, line_end, body = text.partition("\n")
    k = head.count(",")
    if not line_end or k == 0:  # no data row; one column (whose blank rows would pass for rows)
        return None
    raw = body.encode("utf-8")
    b = np.frombuffer(raw, np.uint8)  # ',' and LF never occur inside a multi-byte character
    seps = np.flatnonzero((b == 44) | (b == 10))
    ends = np.flatnonzero(b[seps] == 10)  # line j ends at the (j + 1)(k + 1)-th separator
    n = ends.size + 1
    if seps.size != n * (k + 1) - 1 or np.any(ends != np.arange(1, n) * (k + 1) - 1):
        return None
    return _Plain(head.split(","), body, raw, seps, k + 1)


class _Fields(Mapping):
    """{column: its fields' text} of a `_Plain` file, read when first asked for: a
    first column cut out of the bytes (the group labels, an extra column), else
    (a second one, or a wide one) every column at once, by one split of the text."""

    def __init__(self, header, plain):
        self._index, self._plain, self._cols = {c: j for j, c in enumerate(header)}, plain, {}

    def __getitem__(self, c):
        if c not in self._cols:
            cut = None if self._cols else self._plain.column(self._index[c])
            if cut is None:
                self._cols = dict(zip(self._index, self._plain.columns(), strict=True))
            else:
                self._cols[c] = cut
        return self._cols[c]

    def __contains__(self, c):  # without reading the column
        return c in self._index

    def __iter__(self):
        return iter(self._index)

    def __len__(self):
        return len(self._index)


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


def load_csv(path: str | PathLike, *, spin_law: "str | SpinLaw | None" = "linear", measured: bool = True) -> Dataset:
    """Load and validate a drop data set from a CSV file.

    One row per drop, SI units, a header row; the file is read as UTF-8 (a
    byte-order mark dropped), comma-delimited, and blank rows are skipped. Required
    columns: ``d`` sphere diameter [m], ``rho`` sphere density [kg/m^3], ``rho_g``
    grain density [kg/m^3], ``phi`` packing fraction (dimensionless), ``h`` drop
    height [m], ``omega`` spin relative to the bed [rad/s] and ``delta`` measured
    final depth [m]. Optional: ``group`` (text label, default "all"), ``sigma``
    (depth uncertainty [m]; absent means equal weights) and ``g`` (gravity [m/s^2],
    default 9.81). Any other column is kept as text and written back by
    `write_predictions`. `Dataset.from_columns` takes the same columns in memory.

    Args:
        path: the CSV file.
        spin_law: the law the data will be fitted with, a name or `SpinLaw`; only
            its existence is checked here (None: not at all). Whether
            |chi(nu)| < 1 holds depends on the law's parameters, so that is checked
            where they are known (prediction and fitting).
        measured: if False (for prediction), the ``delta`` column is optional; its
            entry in `Dataset.columns` is then None when absent.

    Returns:
        The validated `Dataset`; its `lines` are the file lines of the rows
            (header = line 1).

    Raises:
        DataError: naming the file and, where it applies, the line and the column,
            e.g. ``data.csv, line 3, column 'h': -0.0688 is not >= 0``, for a
            missing or unreadable file, a file that is not UTF-8 or not readable as
            CSV (a quote never closed), an empty file or a header without rows,
            missing required or duplicate columns, a row of the wrong length, a
            value that is empty, not a number or not finite, a value out of range
            (d, rho, rho_g, delta, sigma, g > 0; h >= 0; 0 < phi < 1), an empty
            group label, and a drop with h = 0 and omega != 0
            (nu = omega d / sqrt(2 g h) undefined, so no spin law applies). A missing
            column's message shows the header read, and says when another delimiter
            (;, tab, |, space) splits it into the required names and which names
            carry a unit ("d[m]", "d (m)", "d_m"; values are SI).
        ValueError: for an unknown spin_law name.

    Warns:
        UnitWarning: at most once per column, for values valid but outside the
            plausible SI ranges of `PLAUSIBLE` (d 0.2 mm to 0.5 m; rho, rho_g 50 to
            25000 kg/m^3; phi 0.3 to 0.74; h up to 10 m; delta 10 um to 1 m and 0.01
            to 20 d; sigma 1e-4 to 1 delta; rim speed |omega| d / 2 up to 30 m/s; nu
            up to 30), naming the file, the first such row, the column, how many
            rows, and the units (cm, mm, g/cm^3, rpm) under which the whole column
            would be plausible, e.g. ``data.csv, line 5, column 'h': 100 (21 of 103
            rows above 10 m; plausible: h from 0 to 10 m); the whole column is
            plausible in cm or mm: give h in m``, or the column it looks swapped
            with (one warning for both). Spins that are all round rad/s values
            written in rpm (19.0986 for 2 rad/s) warn too (`_data.plausible`). The
            messages are kept in `Dataset.warnings`, first in those of a fit of the
            data.
    """
    path = str(path)
    if spin_law is not None and not hasattr(spin_law, "chi"):
        from .._physics.spin import SPIN_LAWS  # deferred: the name check is the only use

        if spin_law not in SPIN_LAWS:
            raise ValueError(f"unknown spin_law {spin_law!r}; choose one of {sorted(SPIN_LAWS)}")
    text, view, (header, columns, lines) = _read_columns(path, _required(measured), None)
    if view is not None:
        try:
            numeric = numeric_columns(header)
            table = view.numbers([header.index(c) for c in numeric])  # C speed, where numpy's reader reads them
            numbers = None if table is None else checked_columns(dict(zip(numeric, table.T)))
            return _dataset(path, header, columns, lines, "line", columns, numbers=numbers)
        except DataError:  # read again by the csv module: it skips blank rows, and the message is its reading's
            header, columns, lines = _csv_columns(path, text, _required(measured), None)
    return _dataset(path, header, columns, lines, "line", columns)


def file_columns(path, required, units):
    """(header, {column: list of its fields' text}, the file line of each row) of a
    CSV file, read and checked as `load_csv` reads one: its header has the
    `required` columns (units: every known column's SI unit, for the message of a
    missing one), every row its number of fields, and there is a row."""
    return _read_columns(str(path), required, units)[2]


def _read_columns(path, required, units):
    """(the file's text, its `_Plain` view or None, (header, columns, lines)): the
    columns of a plain file read lazily (`_Fields`, row i on line i + 2) where its
    header passes (`_header`), else as the csv module reads the text (`_csv_columns`,
    whose message is the one given)."""
    text = _read_text(path)
    view = plain(text)
    if view is not None:
        try:
            header = _header(path, view.head, required, units)
            return text, view, (header, _Fields(header, view), range(2, view.n + 2))
        except DataError:
            pass
    return text, None, _csv_columns(path, text, required, units)


def _csv_columns(path, text, required, units):
    """(header, {column: list of its fields' text}, the file line of each row) of a
    CSV text read by the csv module (which skips blank rows): its header checked
    (`_header`), every row its number of fields, and a row."""
    header, rows = _csv_rows(path, text)
    header = _header(path, header, required, units)
    if not rows:
        raise DataError(f"{_where(path)}: header but no data rows")
    for line, fields in rows:
        if len(fields) != len(header):
            raise DataError(f"{_where(path, f'line {line}')}: {len(fields)} fields, the header has {len(header)}")
    return header, {c: list(col) for c, col in zip(header, zip(*(f for _, f in rows)), strict=True)}, \
        [line for line, _ in rows]


def _header(path, header, required, units):
    """A file's header row, checked (`_check_header`)."""
    if not any(s.strip() for s in header):
        raise DataError(f"{_where(path, 'line 1')}: empty header row")
    return _check_header(path, "line 1", header, required, delimiter=",", units=units)


def write_predictions(path: str | PathLike, ds: Dataset, predicted: "ArrayLike", residual: "ArrayLike | None",
                      extra_columns: "Mapping[str, ArrayLike] | None" = None) -> None:
    """Write `ds` to CSV at `path` with predictions appended.

    Every row of `ds` in its order with all its columns in header order, values as
    read (text; the parsed values for a Dataset built from columns or by hand), then
    ``delta_pred`` and ``residual``, then each of `extra_columns`, in the dict's
    order. The file is written atomically.

    Args:
        path: the CSV file to write.
        ds: the `Dataset`.
        predicted: the predicted final depth [m] of each row, shape (ds.n,): the
            ``delta_pred`` column.
        residual: the ``residual`` column as given, shape (ds.n,), e.g.
            delta - delta_pred [m]; None: no residual column, as for drops without a
            measured depth.
        extra_columns: name -> array of length ds.n, e.g. ``delta_stderr`` [m];
            None: none.

    Raises:
        ValueError: for a new column already in `ds` or of the wrong length.
        OSError: when the file cannot be written.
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
