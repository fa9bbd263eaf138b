"""Trajectory data: a long table of frames, one row per frame of a filmed (or
simulated) drop, read from a CSV file or from columns in memory into
`Trajectories`, with the checks and messages of `load_csv`.

numpy and the standard library only: loading a file never imports a solver.
"""

import dataclasses
import numbers
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from os import PathLike

import numpy as np

from .csvfile import file_columns
from .drops import DEFAULT_G, DEFAULT_GROUP, Dataset, UnitWarning, _frozen, _numeric_arrays, mapping_columns
from .plausible import SI_UNITS, plausibility
from .values import DataError, _show, _where, read_values

CONDITIONS = ("d", "rho", "rho_g", "phi", "h", "omega")
REQUIRED = ("drop",) + CONDITIONS + ("t", "z")
OPTIONAL_NUMERIC = ("sigma_z", "g")
_NUMERIC = CONDITIONS + ("t", "z") + OPTIONAL_NUMERIC
_UNITS = {**SI_UNITS, "g": "m/s^2", "group": "1", "drop": "1", "t": "s", "z": "m", "sigma_z": "m"}


@dataclass(frozen=True)
class Trajectories:
    """Validated trajectories: the frames of every drop and each drop's conditions.

    `load_trajectories` builds one. It is frozen and its arrays are read-only.
    Below, n_frames is the number of frames (rows) and n_drops the number of drops.

    Attributes:
        path: the file it came from, or the name given for columns in memory.
        drops: the drop ids as text, in the order of their first frame (n_drops,).
        conditions: {name: float64 array (n_drops,)}, each drop's conditions:
            ``d`` sphere diameter [m], ``rho`` sphere density [kg/m^3], ``rho_g``
            grain density [kg/m^3], ``phi`` packing fraction (dimensionless), ``h``
            drop height [m], ``omega`` spin relative to the bed [rad/s] and ``g``
            gravity [m/s^2] (9.81 without a ``g`` column).
        group: str array (n_drops,), each drop's group label ("all" without a
            ``group`` column).
        drop: int array (n_frames,), each frame's drop, an index into `drops`.
        t: float64 array (n_frames,), each frame's time [s] (on the camera's clock:
            the contact need not be at t = 0).
        z: float64 array (n_frames,), each frame's depth below the free surface
            [m], positive downward.
        sigma_z: float64 array (n_frames,), each frame's depth uncertainty [m];
            None without a ``sigma_z`` column (equal weights).
        lines: int array (n_frames,), the number naming each frame in messages: its
            file line (header = line 1), or its index (from 0) in the columns given.
        row_kind: "line" or "index", which of the two `lines` holds.
        warnings: the `UnitWarning` messages of values outside the plausible SI
            ranges, as they were warned when the data were read.
    """

    path: str
    drops: tuple[str, ...]
    conditions: dict
    group: np.ndarray
    drop: np.ndarray
    t: np.ndarray
    z: np.ndarray
    sigma_z: np.ndarray | None
    lines: np.ndarray
    row_kind: str = "line"
    warnings: tuple[str, ...] = ()

    @property
    def n_drops(self) -> int:
        """Number of drops, an int."""
        return len(self.drops)

    @property
    def n_frames(self) -> int:
        """Number of frames (rows), an int."""
        return int(self.t.shape[0])

    def frames(self, i: int) -> np.ndarray:
        """The frames of drop i, in their order.

        Args:
            i: the drop's 0-based position in `drops`.

        Returns:
            An int array of positions into the per-frame arrays (`t`, `z`, ...).
        """
        return np.flatnonzero(self.drop == i)

    def depths(self) -> "Dataset":
        """Each drop's final depth, its last frame's z, as a data set of depths that
        `jaxpen.fit` takes.

        A drop whose last two frames still differ by more than three times the
        last's sigma_z (without sigma_z, by more than 0.1 % of its depth) may not
        have come to rest: a `UserWarning` names the first such drop, and the
        message stays with the data set (`Dataset.warnings`), as the trajectories'
        own warnings do.

        Returns:
            A `Dataset`, one row per drop in the order of `drops`: the conditions,
                ``g``, ``group`` (where a group column was read), ``delta`` the last
                z [m] and ``sigma`` the last sigma_z [m] (where given); its rows
                are labelled by index, its extra column ``drop`` holds the ids.
        """
        # each drop's last frame and the one before it (the last again for a drop of one
        # frame): a drop's frames are in time order, but need not be adjacent
        pos = np.arange(self.n_frames)
        last = np.full(self.n_drops, -1)
        np.maximum.at(last, self.drop, pos)
        before = pos != last[self.drop]
        prev = np.full(self.n_drops, -1)
        np.maximum.at(prev, self.drop[before], pos[before])
        prev = np.where(prev < 0, last, prev)
        cols = {**self.conditions, "group": self.group, "delta": self.z[last],
                "drop": np.array(self.drops, dtype=object)}
        if self.sigma_z is not None:
            cols["sigma"] = self.sigma_z[last]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnitWarning)  # warned when the trajectories were read
            ds = Dataset.from_columns(cols, name=f"{self.path} (final depths)")
        step = np.abs(self.z[last] - self.z[prev])
        moving = step > (3.0 * self.sigma_z[last] if self.sigma_z is not None else 1e-3 * self.z[last])
        notes = list(self.warnings)
        if moving.any():
            k = int(np.argmax(moving))
            notes.append(f"{self.path}, {self.row_kind} {self.lines[last[k]]}: drop {self.drops[k]!r} moves "
                         f"{step[k]:.3g} m between its last two frames ({int(moving.sum())} of {self.n_drops} drops "
                         "do): it may not have come to rest, and its last z may be short of its final depth")
            warnings.warn(notes[-1], UserWarning, stacklevel=2)
        return dataclasses.replace(ds, warnings=tuple(notes))


def load_trajectories(source: "str | PathLike | Mapping", *, name: str = "<columns>") -> Trajectories:
    """Load and validate trajectories from a long CSV file or from columns in memory.

    One row per frame, SI units, a header row. Required columns: ``drop`` (the
    drop's id, text or a whole number), the drop's conditions ``d`` sphere
    diameter [m], ``rho`` sphere density [kg/m^3], ``rho_g`` grain density
    [kg/m^3], ``phi`` packing fraction (dimensionless), ``h`` drop height [m] and
    ``omega`` spin relative to the bed [rad/s], the same on every row of a drop;
    ``t`` the frame's time [s], strictly increasing within a drop (any origin:
    the camera's clock need not start at the contact); ``z`` the frame's depth
    below the free surface [m], positive downward, >= 0. Optional: ``sigma_z`` (depth
    uncertainty [m]), ``group`` (text label, default "all") and ``g`` (gravity
    [m/s^2], default 9.81), the last two constant within a drop. A drop's rows need not be
    adjacent; other columns are ignored. A file is read as `load_csv` reads one.

    Args:
        source: the CSV file, or a mapping of column name -> 1-d values, one per
            frame (a dict of lists or numpy arrays; a pandas DataFrame works through
            its ``keys()`` and ``[name]``).
        name: what messages call columns given in memory.

    Returns:
        The validated `Trajectories`; its `lines` are the file lines of the frames
            (header = line 1), or their indices (from 0) for columns.

    Raises:
        DataError: naming the file (or `name`) and, where it applies, the line (or
            index) and the column, with the value read, e.g.
            ``traj.csv, line 7, column 't': 0.002 is not after 0.003 on line 6 ...``:
            everything `load_csv` refuses in a file or its columns, an empty drop id,
            a drop whose conditions (or group, or g) change between its rows, a time
            not after the drop's frame before it, a z < 0 (``z must be >= 0 m,
            positive downward``), and a drop whose last frame is at the free
            surface (z = 0) or above its first (z positive upward).
        TypeError: for a source that is neither a path nor a mapping.

    Warns:
        UnitWarning: for values valid but outside the plausible SI ranges, as
            `load_csv` warns them: the drops' conditions, and the depth of each drop
            (its last z) and that depth's sigma_z as a depth and its uncertainty.
    """
    if isinstance(source, (str, PathLike)):
        path = str(source)
        header, cols, labels = file_columns(path, REQUIRED, _UNITS)
        row_kind, numbers = "line", None
    else:
        path = name
        keys, header, cols = mapping_columns(source, name, REQUIRED, "load_trajectories")
        labels, row_kind = range(len(cols["drop"])), "index"
        numbers = _numeric_arrays(source, keys, header, _NUMERIC)
    numeric = [c for c in header if c in _NUMERIC]
    values, groups = read_values(path, cols, labels, row_kind, numeric, numbers)
    lines = np.asarray(labels, dtype=int)
    n = len(lines)
    v = {c: np.asarray(values[c], dtype=np.float64) for c in numeric}
    v.setdefault("g", np.full(n, DEFAULT_G))
    group = np.asarray(groups if groups else [DEFAULT_GROUP] * n, dtype=str)

    def at(i, column=None):
        return _where(path, f"{row_kind} {lines[i]}", column)

    ids, drop = _drop_ids(cols["drop"], at)
    first = np.full(len(ids), n)
    np.minimum.at(first, drop, np.arange(n))
    _same_conditions(v, group, drop, first, ids, cols, lines, row_kind, at)
    order = np.argsort(drop, kind="stable")  # each drop's frames together, in file order
    last = np.zeros(len(ids), int)
    np.maximum.at(last, drop, np.arange(n))
    _times_increase(v["t"], drop, order, ids, cols, lines, row_kind, at)
    _downward(v["z"], first, last, ids, cols, lines, row_kind, at)

    conditions = {c: _frozen(v[c][first]) for c in CONDITIONS + ("g",)}
    notes = _plausible(conditions, v, first, last, ids, cols, at)
    return Trajectories(path=path, drops=tuple(ids), conditions=conditions, group=_frozen(group[first]),
                        drop=_frozen(drop), t=_frozen(v["t"]), z=_frozen(v["z"]),
                        sigma_z=_frozen(v["sigma_z"]) if "sigma_z" in v else None, lines=_frozen(lines),
                        row_kind=row_kind, warnings=tuple(notes))


def _drop_ids(values, at):
    """(ids in the order of their first frame, each row's index into them): the ids
    as text, stripped; a whole number is written as such. DataError for an id that
    is empty or neither text nor a whole number."""
    text = {}
    for x in dict.fromkeys(values):  # the distinct ids, in order
        if isinstance(x, str) and x.strip():
            text[x] = x.strip()
        elif isinstance(x, numbers.Integral) and not isinstance(x, (bool, np.bool_)):
            text[x] = str(int(x))
        else:
            i = next(j for j, y in enumerate(values) if y is x or y == x)
            what = "empty drop id" if isinstance(x, str) else f"{x!r} ({type(x).__name__}) is not a drop id"
            raise DataError(f"{at(i, 'drop')}: {what}" + ("" if isinstance(x, str) else " (text or a whole number)"))
    ids = list(dict.fromkeys(text.values()))
    code = {s: k for k, s in enumerate(ids)}
    return ids, np.fromiter((code[text[x]] for x in values), int, len(values))


def _same_conditions(v, group, drop, first, ids, cols, lines, row_kind, at):
    """DataError at the first row whose condition (or group, g) differs from its
    drop's first row."""
    checked = [(c, v[c]) for c in CONDITIONS + ("g",)] + [("group", group)]
    rows = [np.flatnonzero(a != a[first[drop]]) for _, a in checked]
    hits = [(r[0], k) for k, r in enumerate(rows) if r.size]
    if not hits:
        return
    i, k = min(hits)
    c = checked[k][0]
    j = first[drop[i]]
    raw = cols.get(c)
    shown, was = (_show(raw[i]), _show(raw[j])) if raw is not None else (f"{v[c][i]:g}", f"{v[c][j]:g}")
    raise DataError(f"{at(i, c)}: {shown}, but {was} on {row_kind} {lines[j]}, the first frame of drop "
                    f"{ids[drop[i]]!r}: a drop's conditions are the same on each of its rows")


def _times_increase(t, drop, order, ids, cols, lines, row_kind, at):
    """DataError at the first frame (in file order) whose time is not after that of
    its drop's frame before it."""
    same = drop[order][1:] == drop[order][:-1]
    bad = same & ~(t[order][1:] > t[order][:-1])
    if not bad.any():
        return
    i, j = min((order[1:][bad][k], order[:-1][bad][k]) for k in range(int(bad.sum())))
    raise DataError(f"{at(i, 't')}: {_show(cols['t'][i])} is not after {_show(cols['t'][j])} on {row_kind} "
                    f"{lines[j]}, the frame of drop {ids[drop[i]]!r} before it: times must increase within a drop")


def _downward(z, first, last, ids, cols, lines, row_kind, at):
    """DataError at the first frame (in file order) with z < 0, else for the first
    drop whose last frame is at the free surface or above its first frame: z is
    the depth below the free surface, positive downward."""
    negative = np.flatnonzero(z < 0)
    if negative.size:
        i = negative[0]
        raise DataError(f"{at(i, 'z')}: {_show(cols['z'][i])} is < 0: z must be >= 0 m, positive downward "
                        "(the depth below the free surface)")
    for k in range(len(ids)):
        i, j = last[k], first[k]
        if z[i] == 0:
            raise DataError(f"{at(i, 'z')}: {_show(cols['z'][i])}, the last frame of drop {ids[k]!r}, is not > 0: "
                            "the sphere never enters the bed; z is the depth below the free surface, "
                            "positive downward")
        if z[i] < z[j]:
            raise DataError(f"{at(i, 'z')}: {_show(cols['z'][i])}, the last frame of drop {ids[k]!r}, is above "
                            f"{_show(cols['z'][j])} on {row_kind} {lines[j]}, its first: the sphere rises; z is the "
                            "depth below the free surface, positive downward")


def _plausible(conditions, v, first, last, ids, cols, at):
    """The UnitWarning messages (warned) of the drops' conditions and depths outside
    the plausible SI ranges (`plausibility`, one row per drop; a drop's depth is its
    last z, with the sigma_z of that frame), worded for drops and the file's columns."""
    table = {**conditions, "delta": v["z"][last], "sigma": v["sigma_z"][last] if "sigma_z" in v else None}
    column = {"delta": "z", "sigma": "sigma_z"}
    notes = []
    for c, k, what in plausibility(table, len(ids)):
        name = column.get(c, c)
        i = last[k] if c in column else first[k]
        role = (f" (the last {name} of drop {ids[k]!r}, read as its depth {'uncertainty ' * (c == 'sigma')}{c})"
                if c in column else "")
        raw = cols.get(name)
        what = what.replace(" rows ", " drops ").replace(f"give {c} in", f"give {name} in") \
            .replace(f"units of {c} (", f"units of {name} (")  # one row per drop, named by the file's column
        notes.append(f"{at(i, name)}: {_show(raw[i]) if raw is not None else f'{table[c][k]:g}'}{role} {what}")
        warnings.warn(notes[-1], UnitWarning, stacklevel=3)  # stacklevel: the caller of load_trajectories
    return notes
