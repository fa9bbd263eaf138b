"""Drop data sets as CSV: loading with validation, configuration ids, writing predictions.

One row per drop, SI units, a header row. Required columns:

    d      sphere diameter [m]            rho    sphere density [kg/m^3]
    rho_g  grain density [kg/m^3]         phi    packing fraction [1]
    h      drop height [m]                omega  spin relative to the bed [rad/s]
    delta  measured final depth [m]

Optional: ``group`` (text label, default "all"), ``sigma`` (depth uncertainty [m];
absent means equal weights), ``g`` (gravity [m/s^2], default 9.81). Any other column
is kept as text and written back by `write_predictions`.

numpy and the standard library only: loading a file never imports a solver.
"""

import csv
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

REQUIRED = ("d", "rho", "rho_g", "phi", "h", "omega", "delta")
OPTIONAL_NUMERIC = ("sigma", "g")
DEFAULT_G = 9.81  # m/s^2
DEFAULT_GROUP = "all"

# column -> (test that the value is valid, what a bad value violates)
_RANGES = {
    "d": (lambda x: x > 0, "> 0"),
    "rho": (lambda x: x > 0, "> 0"),
    "rho_g": (lambda x: x > 0, "> 0"),
    "phi": (lambda x: 0 < x < 1, "in (0, 1)"),
    "h": (lambda x: x >= 0, ">= 0"),
    "omega": (lambda x: True, ""),
    "delta": (lambda x: x > 0, "> 0"),
    "sigma": (lambda x: x > 0, "> 0"),
    "g": (lambda x: x > 0, "> 0"),
}

# column -> (looks wrong, hint): values plausible only in mm or g/cm^3, not SI
_UNIT_HINTS = {
    "d": (lambda a: a > 1, "d > 1 m: looks like millimetres; give d in m"),
    "h": (lambda a: a > 20, "h > 20 m: looks like millimetres; give h in m"),
    "delta": (lambda a: a > 1, "delta > 1 m: looks like millimetres; give delta in m"),
    "rho": (lambda a: a < 100, "rho < 100 kg/m^3: looks like g/cm^3; give rho in kg/m^3"),
    "rho_g": (lambda a: a < 100, "rho_g < 100 kg/m^3: looks like g/cm^3; give rho_g in kg/m^3"),
}


class DataError(ValueError):
    """A data file that cannot be used; the message names the file and, where it
    applies, the file line (header = line 1) and the column."""


class UnitWarning(UserWarning):
    """Values that look like millimetres or g/cm^3 where SI units are expected."""


def _where(path, line=None, column=None):
    parts = [str(path)]
    if line is not None:
        parts.append(f"line {line}")
    if column is not None:
        parts.append(f"column {column!r}")
    return ", ".join(parts)


@dataclass(frozen=True)
class Dataset:
    """A validated data set (see module docstring for columns and units).

    path: file it came from. columns: float64 arrays ``d, rho, rho_g, phi, h, omega,
    delta, g`` and ``sigma`` (None when the file has no sigma column). group: str
    array of labels. extra: non-standard columns as text, in header order.
    header: column names in file order. lines: file line number of each row
    (header = line 1). text: every column as read (text), so rows can be written
    back unchanged; None for a Dataset built by hand.
    """

    path: str
    columns: dict
    group: np.ndarray
    extra: dict
    header: list
    lines: np.ndarray
    text: dict | None = field(default=None, repr=False)

    @property
    def n(self):
        """Number of drops (rows)."""
        return int(self.lines.shape[0])

    def subset(self, mask):
        """The rows selected by a boolean mask or an index array, order kept."""
        idx = np.arange(self.n)[np.asarray(mask)]
        take = lambda v: None if v is None else _frozen(np.asarray(v)[idx])
        pick = lambda lst: [lst[i] for i in idx]
        return Dataset(
            path=self.path,
            columns={k: take(v) for k, v in self.columns.items()},
            group=take(self.group),
            extra={k: pick(v) for k, v in self.extra.items()},
            header=list(self.header),
            lines=take(self.lines),
            text=None if self.text is None else {k: pick(v) for k, v in self.text.items()},
        )


def _frozen(a):
    a.flags.writeable = False  # a frozen Dataset should not change under a caller
    return a


def _number(path, line, column, s):
    s = s.strip()
    if s == "":
        raise DataError(f"{_where(path, line, column)}: empty value")
    try:
        x = float(s)
    except ValueError:
        raise DataError(f"{_where(path, line, column)}: {s!r} is not a number") from None
    if not math.isfinite(x):
        raise DataError(f"{_where(path, line, column)}: {s} is not a finite number")
    ok, rule = _RANGES[column]
    if not ok(x):
        raise DataError(f"{_where(path, line, column)}: {s} is not {rule}")
    return x


def _read_rows(path):
    """Header and (line number, fields) of each non-blank data row."""
    try:
        # utf-8-sig: spreadsheet exports often start with a byte-order mark
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            try:
                header = next(reader)
            except StopIteration:
                raise DataError(f"{_where(path)}: empty file (no header row)") from None
            rows, start = [], reader.line_num + 1
            for fields in reader:
                if any(s.strip() for s in fields):
                    rows.append((start, fields))
                start = reader.line_num + 1  # a quoted field may span lines
    except OSError as e:
        raise DataError(f"{_where(path)}: cannot read file ({e.strerror or e})") from None
    except (csv.Error, UnicodeDecodeError) as e:
        raise DataError(f"{_where(path)}: not a readable CSV file ({e})") from None
    return header, rows


def _check_header(path, header, required=REQUIRED):
    header = [name.strip() for name in header]
    if not any(header):
        raise DataError(f"{_where(path, 1)}: empty header row")
    for i, name in enumerate(header):
        if name == "":
            raise DataError(f"{_where(path, 1)}: column {i + 1} has no name")
        if name in header[:i]:
            raise DataError(f"{_where(path, 1, name)}: duplicate column name")
    missing = [c for c in required if c not in header]
    if missing:
        raise DataError(
            f"{_where(path, 1)}: missing required column(s) {', '.join(map(repr, missing))}"
            f" (required: {', '.join(required)})"
        )
    return header


def load_csv(path, *, spin_law="linear", measured=True):
    """Load and validate a drop data set; returns a `Dataset`.

    Raises `DataError` (file, line, column in the message) for a missing or
    unreadable file, an empty file or a header without rows, missing required or
    duplicate columns, a row of the wrong length, a value that is empty, not a
    number or not finite, a value out of range (d, rho, rho_g, delta, sigma, g > 0;
    h >= 0; 0 < phi < 1), and a drop with h = 0 and omega != 0 (nu = omega d /
    sqrt(2 g h) undefined, so no spin law applies). Warns `UnitWarning` once per
    column for values that look like mm (d, delta > 1 m; h > 20 m) or g/cm^3
    (rho, rho_g < 100 kg/m^3).

    measured: if False (for prediction), the ``delta`` column is optional; its
    entry in ``columns`` is then None when absent.

    spin_law: the law the data will be fitted with, a name or `SpinLaw`; only its
    existence is checked here. Whether |chi(nu)| < 1 holds depends on the law's
    parameters, so that is checked where they are known (prediction and fitting).
    """
    path = str(path)
    if spin_law is not None and not hasattr(spin_law, "chi"):
        from ._spin import SPIN_LAWS  # deferred: the name check is the only use

        if spin_law not in SPIN_LAWS:
            raise ValueError(f"unknown spin_law {spin_law!r}; choose one of {sorted(SPIN_LAWS)}")

    header, rows = _read_rows(path)
    header = _check_header(path, header, REQUIRED if measured else tuple(c for c in REQUIRED if c != "delta"))
    if not rows:
        raise DataError(f"{_where(path)}: header but no data rows")

    numeric = [c for c in header if c in REQUIRED or c in OPTIONAL_NUMERIC]
    values = {c: [] for c in numeric}
    text = {c: [] for c in header}
    groups, lines = [], []
    for line, fields in rows:
        if len(fields) != len(header):
            raise DataError(f"{_where(path, line)}: {len(fields)} fields, the header has {len(header)}")
        for c, s in zip(header, fields):
            text[c].append(s)
        row = {c: _number(path, line, c, s) for c, s in zip(header, fields) if c in values}
        if row["h"] == 0 and row["omega"] != 0:
            raise DataError(
                f"{_where(path, line, 'omega')}: omega = {row['omega']:g} rad/s with h = 0: "
                "nu = omega d / sqrt(2 g h) is undefined (a spinning drop needs h > 0)"
            )
        for c in numeric:
            values[c].append(row[c])
        if "group" in text:
            label = text["group"][-1].strip()
            if label == "":
                raise DataError(f"{_where(path, line, 'group')}: empty group label")
            groups.append(label)
        lines.append(line)

    lines = np.asarray(lines, dtype=int)
    columns = {c: np.asarray(values[c], dtype=np.float64) for c in numeric}
    columns.setdefault("g", np.full(len(lines), DEFAULT_G))
    columns.setdefault("sigma", None)
    columns.setdefault("delta", None)
    for c, (looks_wrong, hint) in _UNIT_HINTS.items():
        if columns[c] is None:
            continue
        bad = np.flatnonzero(looks_wrong(columns[c]))
        if bad.size:
            i = bad[0]
            warnings.warn(
                f"{_where(path, lines[i], c)}: {text[c][i].strip()} ({bad.size} of {len(lines)} rows): {hint}",
                UnitWarning,
                stacklevel=2,
            )

    known = set(REQUIRED) | set(OPTIONAL_NUMERIC) | {"group"}
    return Dataset(
        path=path,
        columns={k: None if v is None else _frozen(v) for k, v in columns.items()},
        group=_frozen(np.asarray(groups if groups else [DEFAULT_GROUP] * len(lines), dtype=str)),
        extra={c: text[c] for c in header if c not in known},
        header=header,
        lines=_frozen(lines),
        text=text,
    )


def configuration_keys(ds):
    """Integer id per row, equal for rows of one configuration: the same (d, rho,
    rho_g, phi, h, group), floats compared after rounding to 12 significant digits
    (so values that differ only by float noise match). Ids count from 0 in order of
    first appearance. omega (and delta) may differ within a configuration."""
    c = ds.columns
    cols = [c[k] for k in ("d", "rho", "rho_g", "phi", "h")]
    ids, out = {}, np.empty(ds.n, dtype=int)
    for i in range(ds.n):
        key = tuple(f"{float(a[i]):.11e}" for a in cols) + (str(ds.group[i]),)
        out[i] = ids.setdefault(key, len(ids))
    return out


def _fmt(x):
    return repr(float(x))  # shortest text that reads back to the same float64


def write_predictions(path, ds, predicted, residual, extra_columns=None):
    """Write `ds` to CSV at `path` with predictions appended.

    Every row of `ds` in its order with all its columns in header order, values as
    read (text), then ``delta_pred`` [m] and ``residual`` (as given, e.g. delta -
    delta_pred [m]), then each of `extra_columns` (name -> array of length ds.n,
    e.g. ``delta_stderr``), in the dict's order.
    """
    new = {"delta_pred": predicted, "residual": residual, **(extra_columns or {})}
    for name, v in new.items():
        if name in ds.header:
            raise ValueError(f"write_predictions: column {name!r} is already in {ds.path}")
        if np.shape(v) != (ds.n,):
            raise ValueError(f"write_predictions: {name!r} has shape {np.shape(v)}, expected ({ds.n},)")
    new = {k: np.asarray(v, dtype=np.float64) for k, v in new.items()}
    text = ds.text
    if text is None:  # built by hand: write the parsed values
        text = {c: [_fmt(x) for x in ds.columns[c]] for c in ds.header if ds.columns.get(c) is not None}
        text.update(ds.extra)
        if "group" in ds.header:
            text["group"] = [str(s) for s in ds.group]
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(list(ds.header) + list(new))
        for i in range(ds.n):
            w.writerow([text[c][i] for c in ds.header] + [_fmt(v[i]) for v in new.values()])
