"""The checks of a data set's values, one by one and a whole column at once, and
the error that names where a value failed (file or columns, row, column).

numpy and the check table only: the CSV reader and `Dataset.from_columns` (`_data.csvfile`, `_data.drops`) word
their messages here.
"""

import math
import numbers

import numpy as np

from .checks import QUANTITIES


class DataError(ValueError):
    """A data set that cannot be used (a `ValueError`), raised at its first problem.

    Raised by `load_csv` and `Dataset.from_columns`, and by what takes a data set's
    file or columns (a fit, a prediction). The message names the file (or the name
    given to `Dataset.from_columns`) and, where it applies, the row (file line,
    header = line 1, or column index) and the column, e.g.
    ``bad.csv, line 3, column 'h': -0.0688 is not >= 0``.
    """


def _where(source, row=None, column=None):
    """Message prefix; row is a label such as "line 4" or "index 3"."""
    parts = [str(source)]
    if row is not None:
        parts.append(row)
    if column is not None:
        parts.append(f"column {column!r}")
    return ", ".join(parts)


def _show(v):
    """A value as messages quote it: text as written (stripped), a number by str()."""
    return v.strip() if isinstance(v, str) else str(v)


def _number(source, row, column, v):
    """The float of value v of a numeric column, checked: v is CSV text or a number."""
    if isinstance(v, str):
        s = v.strip()
        if s == "":
            raise DataError(f"{_where(source, row, column)}: empty value")
        try:
            x = float(s)
        except ValueError:
            raise DataError(f"{_where(source, row, column)}: {s!r} is not a number") from None
    elif isinstance(v, (bool, np.bool_)):  # bool is an int to Python, but True as 1.0 is never meant
        raise DataError(f"{_where(source, row, column)}: {v!r} is a boolean, not a number")
    elif isinstance(v, numbers.Real):  # int, float, numpy integer and floating scalars
        try:
            x = float(v)
        except OverflowError:  # an int beyond the float range
            x = math.inf
    else:
        raise DataError(f"{_where(source, row, column)}: {v!r} ({type(v).__name__}) is not a number")
    if not math.isfinite(x):
        raise DataError(f"{_where(source, row, column)}: {_show(v)} is not a finite number")
    valid = QUANTITIES[column].valid
    if not valid.holds(x):
        raise DataError(f"{_where(source, row, column)}: {_show(v)} is not {valid.text()}")
    return x


def _label(source, row, v):
    """The group label of value v, stripped: text, not empty."""
    if not isinstance(v, str):
        raise DataError(f"{_where(source, row, 'group')}: {v!r} ({type(v).__name__}) is not a text label")
    if v.strip() == "":
        raise DataError(f"{_where(source, row, 'group')}: empty group label")
    return v.strip()


def checked_columns(arrays):
    """arrays ({column: float64 array}, the numeric columns) where every value
    passes the checks of `_number` and the h = 0 spin check of `_checked_rows`;
    else None."""
    ok = all(np.all(np.isfinite(a) & QUANTITIES[c].valid.holds(a)) for c, a in arrays.items())
    return arrays if ok and not np.any((arrays["h"] == 0) & (arrays["omega"] != 0)) else None


def _parsed(cols, numeric):
    """{column: float64 array} of the numeric columns when every value is CSV text
    that passes every check of `_number` and the h = 0 spin check (the same numbers
    as `_checked_rows` reads, at C speed); else None."""
    out = {}
    for c in numeric:
        if not isinstance(cols[c], list) and set(map(type, cols[c])) != {str}:  # a file's columns: lists of text
            return None
        try:
            out[c] = np.fromiter(map(float, cols[c]), np.float64, len(cols[c]))  # float() strips, as `_number` does
        except ValueError:
            return None
    return checked_columns(out)


def read_values(source, cols, labels, row_kind, numeric, numbers=None):
    """(the numeric columns, the group labels: [] without a group column) of a
    table's columns `cols`: `numbers` (checked, or None) or whole columns parsed
    at C speed (`_parsed`), the labels stripped; where either fails, every row
    read on its own (`_checked_rows`), so that the first bad value raises, naming
    its row and column."""
    values = numbers if numbers is not None else _parsed(cols, numeric)
    groups = _stripped_labels(cols["group"]) if "group" in cols else []
    if values is None or groups is None:
        values, groups = _checked_rows(source, cols, labels, row_kind, numeric)
    return values, groups


def _stripped_labels(values):
    """The group labels stripped, when each is text and not empty; else None."""
    distinct = set(values)  # few: strip each once
    if any(type(v) is not str for v in distinct):
        return None
    if all(v == v.strip() != "" for v in distinct):
        return list(values)
    stripped = {v: v.strip() for v in distinct}
    return None if "" in stripped.values() else [stripped[v] for v in values]


def _checked_rows(source, cols, labels, row_kind, numeric):
    """The numeric columns and group labels read row by row, each value checked:
    the first bad one raises, naming its row and column."""
    values, groups = {c: [] for c in numeric}, []
    for i, line in enumerate(labels):
        at = f"{row_kind} {line}"
        row = {c: _number(source, at, c, cols[c][i]) for c in numeric}
        if row["h"] == 0 and row["omega"] != 0:
            raise DataError(
                f"{_where(source, at, 'omega')}: omega = {row['omega']:g} rad/s with h = 0: "
                "nu = omega d / sqrt(2 g h) is undefined (a spinning drop needs h > 0)"
            )
        for c in numeric:
            values[c].append(row[c])
        if "group" in cols:
            groups.append(_label(source, at, cols["group"][i]))
    return values, groups
