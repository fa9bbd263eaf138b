"""`Dataset`, a validated table of drops, built from columns in memory or by the CSV
reader (`jaxpen._data.csvfile`) with the same checks; the configuration ids of its rows.

numpy and the standard library only: a data set never imports a solver.
"""

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from .._files.io import header_help
from .bed import ConfinementWarning, bed_notes
from .plausible import SI_UNITS, plausibility
from .values import DataError, _show, _where, checked_columns, read_values

if TYPE_CHECKING:  # the annotation only: numpy.typing is not loaded at import
    from numpy.typing import ArrayLike

REQUIRED = ("d", "rho", "rho_g", "phi", "h", "omega", "delta")
OPTIONAL_NUMERIC = ("sigma", "g", "bed_depth", "container_d")
DEFAULT_G = 9.81  # m/s^2
DEFAULT_GROUP = "all"


class UnitWarning(UserWarning):
    """Values of a data set valid but outside the plausible SI ranges of `PLAUSIBLE`.

    Such values are most likely in another unit (mm, cm, g/cm^3, rpm), which the
    message names when one fixes the whole column, or in another column's place,
    which it names when exchanging the two makes both plausible. `load_csv` and
    `Dataset.from_columns` warn it (through `warnings.warn`), once for each
    implausible column: its message names the file or source, the first such row
    and its value, the plausible range and the likely unit or exchange. The
    messages are also kept on the `Dataset` (`warnings`) and in the `FitResult` of
    a fit of it.
    """


def _required(measured):
    return REQUIRED if measured else tuple(c for c in REQUIRED if c != "delta")


@dataclass(frozen=True)
class Dataset:
    """A validated data set: one row per drop, float64 columns in SI units.

    `load_csv` builds one from a file and `from_columns` from columns in memory, with
    the same checks. It is frozen and its arrays are read-only; `subset` takes rows,
    keeping their labels and the warnings. Below, n is the number of drops (`n`).

    Attributes:
        path: the file it came from, or the name given to `from_columns`.
        columns: {name: float64 array (n,)}: ``d`` sphere diameter [m], ``rho``
            sphere density [kg/m^3], ``rho_g`` grain density [kg/m^3], ``phi``
            packing fraction (dimensionless), ``h`` drop height [m], ``omega`` spin
            relative to the bed [rad/s], ``delta`` measured final depth [m] (None
            when absent and not required), ``g`` gravity [m/s^2] (9.81 without a
            ``g`` column) and ``sigma`` depth uncertainty [m] (None when there is no
            sigma column: equal weights).
        group: str array (n,) of the group labels ("all" without a ``group`` column).
        extra: {name: list of str}: the non-standard columns as text, in header order.
        header: the column names in file (or mapping) order.
        lines: int array (n,), the number naming each row in messages: its file line
            (header = line 1) for a file, its index (from 0) in the columns given to
            `from_columns`; `row_label` gives it in words.
        text: {name: list of str}: every column as read (text), so rows can be
            written back unchanged (a mapping that reads a file's columns when
            first asked for); None for a Dataset built from columns or by hand.
        row_kind: "line" or "index", which of the two `lines` holds.
        warnings: the `UnitWarning` messages of its values outside the plausible SI
            ranges (`PLAUSIBLE`), as they were warned when it was read; `fit` and
            `fit_stepwise` carry them into `FitResult.warnings`. A subset keeps those
            of the data it came from.
    """

    path: str
    columns: dict
    group: np.ndarray
    extra: dict
    header: list
    lines: np.ndarray
    text: Mapping | None = field(default=None, repr=False)
    row_kind: str = "line"
    warnings: tuple[str, ...] = ()

    @classmethod
    def from_columns(cls, mapping: Mapping, *, name: str = "<columns>", measured: bool = True) -> "Dataset":
        """A validated Dataset from columns in memory, with the checks of `load_csv`.

        Rows keep their order and none is dropped. Numeric values may be ints, floats
        or numpy integer and float scalars; text is parsed as a CSV field is (so
        numbers held as text work); a boolean is refused rather than read as 0 or 1.
        ``group`` labels must be text; any other column is kept as text (``str`` of
        each value).

        Args:
            mapping: column name -> 1-d array-like with one value per drop (a dict of
                lists or numpy arrays; a pandas DataFrame works through its
                ``keys()`` and ``[name]``), the columns and SI units of `load_csv`:
                d [m], rho [kg/m^3], rho_g [kg/m^3], phi (dimensionless), h [m],
                omega [rad/s], delta [m]; optional group (text), sigma [m] and
                g [m/s^2].
            name: what messages call the data.
            measured: as for `load_csv`: if False (for prediction), the ``delta``
                column is optional.

        Returns:
            The validated `Dataset`. Its `text` is None (so `write_predictions`
                writes the parsed values) and its `lines` hold the row indices
                (from 0).

        Raises:
            TypeError: when mapping is not a mapping of column name -> values (it
                has no ``keys()``).
            DataError: naming `name`, the row index (from 0) and the column, e.g.
                ``<columns>, index 3, column 'h': -0.1 is not >= 0``, for what
                `load_csv` refuses, a column name that is not text, columns of
                unequal length or not 1-d, and empty columns.

        Warns:
            UnitWarning: for values valid but outside the plausible SI ranges, as
                `load_csv` warns them.
        """
        keys, header, cols = mapping_columns(mapping, name, _required(measured), "from_columns")
        return _dataset(name, header, cols, range(len(cols[header[0]])), "index", text=None,
                        numbers=_numeric_arrays(mapping, keys, header))

    @property
    def n(self) -> int:
        """Number of drops (rows), an int."""
        return int(self.lines.shape[0])

    def row_label(self, i: int) -> str:
        """How messages name row i of this Dataset, e.g. "line 5" or "index 3".

        "line N" (its file line, header = line 1) for a file, "index N" (its index in
        the columns given to `from_columns`) otherwise. A subset keeps the labels of
        the original rows.

        Args:
            i: the row's 0-based position in this Dataset.

        Returns:
            The label, a str: `row_kind` and the row's number in `lines`.

        Raises:
            IndexError: for a position outside the rows.
        """
        return f"{self.row_kind} {self.lines[i]}"

    def subset(self, mask: "ArrayLike") -> "Dataset":
        """The rows selected by a boolean mask or an index array, order kept.

        Every column, the group labels, the extra and text columns and the row labels
        (`lines`) are taken; `path`, `header`, `row_kind` and `warnings` are kept.

        Args:
            mask: a boolean array (n,), or an array of 0-based row positions.

        Returns:
            A new `Dataset` of the selected rows: in their order for a mask, in
                the order of the positions for an index array.

        Raises:
            IndexError: for a mask of another length or a position outside the rows.
        """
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

    def to_dict(self) -> dict:
        """The Dataset as JSON types (for fit.json); `from_dict` reads it back.

        Returns:
            A dict of the attributes: ``path``, ``header``, ``row_kind``,
                ``warnings``, ``lines``, ``group``, ``extra``, ``text`` and
                ``columns``, arrays as lists (a numeric column's values in SI units,
                or None).
        """
        return {"path": self.path, "header": list(self.header), "row_kind": self.row_kind,
                "warnings": list(self.warnings),
                "lines": self.lines.tolist(), "group": self.group.tolist(), "extra": self.extra,
                "text": None if self.text is None else dict(self.text),
                "columns": {k: None if v is None else v.tolist() for k, v in self.columns.items()}}

    @classmethod
    def from_dict(cls, d: Mapping) -> "Dataset":
        """The Dataset that `to_dict` wrote.

        Args:
            d: a dict as `to_dict` returns it (read from fit.json); without a
                ``warnings`` entry the Dataset has no warnings.

        Returns:
            The `Dataset`, its arrays read-only.

        Raises:
            KeyError: for a missing entry other than ``warnings``.
        """

        def col(v):
            return None if v is None else _frozen(np.asarray(v, dtype=np.float64))

        return cls(path=str(d["path"]), columns={k: col(v) for k, v in d["columns"].items()},
                   group=_frozen(np.asarray(d["group"], dtype=str)), extra=dict(d["extra"]),
                   header=list(d["header"]), lines=_frozen(np.asarray(d["lines"], dtype=int)),
                   text=d["text"], row_kind=str(d["row_kind"]), warnings=tuple(map(str, d.get("warnings", ()))))


def _frozen(a):
    a.flags.writeable = False  # a frozen Dataset should not change under a caller
    return a


def mapping_columns(mapping, name, required, caller):
    """(keys, header, {column: 1-d object array}) of columns given in memory, checked:
    a mapping with text names, the `required` ones among them (`_check_header`),
    1-d columns of one length, at least one row. caller: what a TypeError names."""
    if not callable(getattr(mapping, "keys", None)):
        raise TypeError(f"{caller}: expected a mapping of column name -> values, got {type(mapping).__name__}")
    keys = list(mapping.keys())
    for k in keys:
        if not isinstance(k, str):
            raise DataError(f"{_where(name)}: column name {k!r} is not text")
    header = _check_header(name, None, keys, required)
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
    return keys, header, dict(zip(header, cols, strict=True))


def _check_header(source, row, header, required, delimiter=None, units=None):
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
            f" (required: {', '.join(required)}). {header_help(header, required, delimiter, units or _UNITS)}"
        )
    return header


_KNOWN = set(REQUIRED) | set(OPTIONAL_NUMERIC) | {"group"}
# every known column's SI unit ("1": none), for `header_help`
_UNITS = {**SI_UNITS, "g": "m/s^2", "bed_depth": "m", "container_d": "m", "group": "1"}


def _numeric_arrays(mapping, keys, header, numeric=REQUIRED + OPTIONAL_NUMERIC):
    """{column: float64 array} of the numeric columns when every one was given as an
    array of numpy's int or float kinds (never a list: numpy reads a True among
    floats as 1.0) and passes every check of `_number` and the h = 0 spin check
    (numeric: the numeric columns' names, a drop table's by default);
    else None, and each row is read on its own, so that a message names the first
    bad row. (At 10^5 rows that loop takes seconds.)"""
    out = {}
    for key, c in zip(keys, header, strict=True):
        if c in numeric:
            v = mapping[key]
            if getattr(getattr(v, "dtype", None), "kind", None) not in ("f", "i", "u"):
                return None
            out[c] = np.asarray(v).astype(np.float64)
    return checked_columns(out)


def numeric_columns(header):
    """The numeric columns of a drop table's header, in its order."""
    return [c for c in header if c in REQUIRED or c in OPTIONAL_NUMERIC]


def _dataset(source, header, cols, labels, row_kind, text, numbers=None):
    """Validate columns into a Dataset: the checks of each value shared by
    `load_csv` and `Dataset.from_columns`. cols: {column: sequence of raw values
    (CSV text or numbers), one per row}, at least one row. labels: the number
    naming each row in messages, after row_kind ("line" or "index"). text: for
    `Dataset.text`. numbers: the numeric columns, checked (`_numeric_arrays`), or
    None. Whole columns are checked at once; where one fails, the rows are read
    one by one, so that the message names the first bad value."""
    numeric = numeric_columns(header)
    values, groups = read_values(source, cols, labels, row_kind, numeric, numbers)
    extra = {c: [v if isinstance(v, str) else str(v) for v in cols[c]] for c in header if c not in _KNOWN}

    lines = np.asarray(labels, dtype=int)
    n = len(lines)
    columns = {c: np.asarray(values[c], dtype=np.float64) for c in numeric}
    columns.setdefault("g", np.full(n, DEFAULT_G))
    for c in ("sigma", "delta", "bed_depth", "container_d"):
        columns.setdefault(c, None)
    notes = []
    for c, i, what in plausibility(columns, n):
        notes.append(f"{_where(source, f'{row_kind} {lines[i]}', c)}: {_show(cols[c][i])} {what}")
        warnings.warn(notes[-1], UnitWarning, stacklevel=3)  # stacklevel: the caller of load_csv or from_columns
    for note in bed_notes(source, columns, lines, row_kind):
        notes.append(note)
        warnings.warn(note, ConfinementWarning, stacklevel=3)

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


def configuration_keys(ds: Dataset) -> np.ndarray:
    """Integer id per row, equal for rows of one configuration.

    A configuration is the same (d, rho, rho_g, phi, h, group), floats compared after
    rounding to 12 significant digits (so values that differ only by float noise
    match). omega (and delta) may differ within a configuration.

    Args:
        ds: the `Dataset`.

    Returns:
        int array (ds.n,): the ids, counting from 0 in order of first appearance.
    """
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
