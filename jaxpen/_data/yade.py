"""A drop simulated by Yade: the sphere's frames of a text file of the kind Yade's
``yade.plot.saveDataTxt`` writes, as the columns of a trajectory
(`load_trajectories`).

Such a file names its columns on a first line that begins with ``#``, and holds
one row of numbers per recorded step, separated by tabs or spaces::

    # t	z	vz
    0.0	0.1075	-0.443
    1e-05	0.10749	-0.4431
    ...

The names are those the script gave ``yade.plot.addData`` (e.g.
``t=O.time, z=O.bodies[sphere].state.pos[2]``), so the reader is told which
columns hold the time and the sphere's height. A name ending in ``.gz`` or
``.bz2`` is read decompressed, as ``saveDataTxt`` writes it. The file is read line
by line. Yade works in SI units; the file records none, so this is the caller's to
know.
"""

import bz2
import gzip
import math
from os import PathLike
from pathlib import Path

import numpy as np

from .lammps import from_contact
from .values import DataError, _where


def read_yade_txt(path: "str | PathLike", *, surface: float, d: float, rho: float, rho_g: float, phi: float,
                  h: float, omega: float = 0.0, g: float = 9.81, t: str = "t", z: str = "z",
                  drop: str | None = None, group: str | None = None) -> dict:
    """The sphere's frames in a Yade text file (``yade.plot.saveDataTxt``), as trajectory columns.

    Each row gives a frame: its time, from column `t` [s], and the depth of the
    sphere's lowest point below the free surface, z = surface - (z_centre - d/2)
    [m], positive downward, from its centre's height in column `z`. Frames before
    the contact (z < 0) are left out. The drop's conditions fill every row, as for
    `jaxpen.read_lammps_dump`.

    Args:
        path: the text file (``.gz`` or ``.bz2`` compressed, or not), in SI units.
        surface: the height of the bed's free surface in the simulation's frame [m].
        d: the sphere's diameter [m].
        rho: the sphere's density [kg/m^3].
        rho_g: the grains' density [kg/m^3].
        phi: the bed's packing fraction (dimensionless).
        h: the drop height [m] (the impact speed sqrt(2 g h)).
        omega: the sphere's spin [rad/s].
        g: gravity [m/s^2].
        t: the name of the time column [s] (Yade's ``O.time``).
        z: the name of the column of the sphere's centre height [m] (its
            ``state.pos[2]``).
        drop: the drop's id (default: the file's name without its suffixes).
        group: the bed's label (default: none, so "all").

    Returns:
        {column: numpy array, one entry per frame}: ``drop``, ``d``, ``rho``,
            ``rho_g``, ``phi``, ``h``, ``omega``, ``g``, ``t`` [s], ``z`` [m]
            (and ``group`` when given).

    Raises:
        DataError: naming the file and line (and the column), for a first line
            that names no columns, a header without `t` or `z`, a row of another
            length than the header, a value that is not a finite number, times
            that do not increase, or no frame at or below the surface.
        ValueError: for a diameter that is not positive, or a surface that is not
            finite.
        FileNotFoundError: for a missing file.
    """
    if not (math.isfinite(d) and d > 0):
        raise ValueError(f"read_yade_txt: d = {d!r} must be positive (SI units: m)")
    if not math.isfinite(surface):
        raise ValueError(f"read_yade_txt: surface = {surface!r} must be a finite height [m]")
    path = str(path)
    suffix = Path(path).suffix
    opener = {".gz": gzip.open, ".bz2": bz2.open}.get(suffix, open)
    times, heights, lines = [], [], []
    with opener(path, "rt", encoding="utf-8") as f:
        head = f.readline()
        if not head.startswith("#") or len(head[1:].split()) == 0:
            raise DataError(f"{_where(path, 'line 1')}: {head.strip()[:60]!r} does not name the columns (Yade's "
                            "saveDataTxt begins with '# name name ...')")
        names = head[1:].split()
        missing = [c for c in (t, z) if c not in names]
        if missing:
            raise DataError(f"{_where(path, 'line 1')}: no column {' or '.join(map(repr, missing))} among {names}; "
                            "name the time and height columns with t= and z=")
        it, iz = names.index(t), names.index(z)
        for line_no, text in enumerate(f, start=2):
            fields = text.split()
            if not fields:
                continue
            if len(fields) != len(names):
                raise DataError(f"{_where(path, f'line {line_no}')}: {len(fields)} values for the {len(names)} "
                                f"columns of line 1")
            values = []
            for name, k in ((t, it), (z, iz)):
                try:
                    values.append(float(fields[k]))
                except ValueError:
                    values.append(math.nan)
                if not math.isfinite(values[-1]):
                    raise DataError(f"{_where(path, f'line {line_no}', name)}: {fields[k]!r} is not a finite number")
            if times and values[0] <= times[-1]:
                raise DataError(f"{_where(path, f'line {line_no}', t)}: t = {values[0]:.9g} s does not follow "
                                f"{times[-1]:.9g} s on line {lines[-1]}: the times must increase")
            times.append(values[0])
            heights.append(values[1])
            lines.append(line_no)
    if not times:
        raise DataError(f"{_where(path)}: no row of numbers after the header")
    name = Path(path).name
    default = name[:-len(suffix)] if suffix in (".gz", ".bz2") else name
    return from_contact(path, np.asarray(times), heights, [f"line {k}" for k in lines],
                        [f"t = {x:.9g} s" for x in times], surface=surface, d=d,
                        conditions=dict(rho=rho, rho_g=rho_g, phi=phi, h=h, omega=omega, g=g),
                        drop=drop if drop is not None else Path(default).stem, group=group)
