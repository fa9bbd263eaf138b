"""A drop simulated by a DEM engine of the LAMMPS family (LAMMPS, LIGGGHTS): the
intruder's frames of a ``dump custom`` text file, as the columns of a trajectory
(`load_trajectories`).

A dump holds snapshots::

    ITEM: TIMESTEP
    1000
    ITEM: NUMBER OF ATOMS
    4509
    ITEM: BOX BOUNDS pp pp fm
    -0.07 0.07
    ...
    ITEM: ATOMS id type x y z vx vy vz
    1 1 0.001 0.002 0.031 0 0 0
    ...

The file is read line by line (its size bounds nothing but the time), keeping the
intruder's row of each snapshot. Its position comes from the column ``z``, ``zu``
(unwrapped) or ``zs`` (scaled by the box). The simulation must use SI units
(``units si``); the dump records no units, so this is the caller's to know.
"""

import math
from os import PathLike
from pathlib import Path

import numpy as np

from .values import DataError, _where

Z_COLUMNS = ("z", "zu", "zs")  # the vertical position, as LAMMPS names it (zs: scaled by the box)


def read_lammps_dump(path: "str | PathLike", *, intruder: int, timestep: float, surface: float, d: float, rho: float,
                     rho_g: float, phi: float, h: float, omega: float = 0.0, g: float = 9.81,
                     drop: str | None = None, group: str | None = None) -> dict:
    """The intruder's frames in a LAMMPS ``dump custom`` file, as trajectory columns.

    Each snapshot gives a frame: its time t = step x timestep [s], and the depth of
    the sphere's lowest point below the free surface, z = surface - (z_centre - d/2)
    [m], positive downward. Frames before the contact (z < 0) are left out. The
    drop's conditions fill every row, so that the result goes to
    `jaxpen.load_trajectories` as it is, or after the columns of other drops are
    appended to it (numpy.concatenate of each column).

    Args:
        path: the dump file (text; LAMMPS' ``dump custom`` or LIGGGHTS' ``dump
            custom``, with an ``id`` column and one of ``z``, ``zu``, ``zs``), in SI
            units (``units si``).
        intruder: the atom id of the sphere.
        timestep: the simulation's timestep [s] (LAMMPS' ``timestep``).
        surface: the height of the bed's free surface in the simulation's frame [m].
        d: the sphere's diameter [m].
        rho: the sphere's density [kg/m^3].
        rho_g: the grains' density [kg/m^3].
        phi: the bed's packing fraction (dimensionless).
        h: the drop height [m] (the impact speed sqrt(2 g h)).
        omega: the sphere's spin [rad/s].
        g: gravity [m/s^2].
        drop: the drop's id (default: the file's name without its suffix).
        group: the bed's label (default: none, so "all").

    Returns:
        {column: numpy array, one entry per frame}: ``drop``, ``d``, ``rho``,
            ``rho_g``, ``phi``, ``h``, ``omega``, ``g``, ``t`` [s], ``z`` [m]
            (and ``group`` when given).

    Raises:
        DataError: naming the file and line (and the column), for a snapshot that is
            not one (an ITEM line out of place, a count that is not a whole number,
            fewer rows than its NUMBER OF ATOMS), an ATOMS header without ``id`` or a
            vertical position, a value that is not a number, a snapshot without the
            intruder, or no frame at or below the surface.
        ValueError: for a timestep or diameter that is not positive, or a surface
            that is not finite.
        FileNotFoundError: for a missing file.
    """
    for name, v in (("timestep", timestep), ("d", d)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"read_lammps_dump: {name} = {v!r} must be positive (SI units: s, m)")
    if not math.isfinite(surface):
        raise ValueError(f"read_lammps_dump: surface = {surface!r} must be a finite height [m]")
    path = str(path)
    steps, heights, lines = [], [], []
    with open(path, encoding="utf-8") as f:
        for step, z, line in _intruder_rows(path, f, int(intruder)):
            steps.append(step)
            heights.append(z)
            lines.append(line)
    if not steps:
        raise DataError(f"{_where(path)}: no snapshot (no 'ITEM: TIMESTEP' line): not a LAMMPS dump")
    return from_contact(path, np.asarray(steps, float) * timestep, heights, [f"line {k}" for k in lines],
                        [f"timestep {k}" for k in steps], surface=surface, d=d,
                        conditions=dict(rho=rho, rho_g=rho_g, phi=phi, h=h, omega=omega, g=g),
                        drop=drop, group=group, what=f"the intruder (id {intruder})")


def from_contact(path, t, heights, where, when, *, surface, d, conditions, drop, group, what="the sphere"):
    """The trajectory columns of a sphere whose centre is at `heights` [m] at times
    `t` [s] (`where`, `when`: each frame's place in the file and its time, as
    messages name them): its depth below `surface`, from the contact on, the drop's
    conditions on every row."""
    depth = surface - (np.asarray(heights, float) - 0.5 * d)
    inside = depth >= 0.0
    if not inside.any():
        raise DataError(f"{_where(path)}: {what} never reaches the surface at {surface:g} m: its lowest point stays "
                        f"{-depth.max():.4g} m above it at the least; check surface, d and which sphere it is")
    first = int(np.argmax(inside))  # from the contact on
    if not inside[first:].all():
        k = first + int(np.argmin(inside[first:]))
        raise DataError(f"{_where(path, where[k])}: {what}'s lowest point is {-depth[k]:.4g} m above the surface at "
                        f"{when[k]}, after it entered the bed: it rebounds out of it, or surface is too low")
    n = len(depth) - first
    cols = {"drop": np.full(n, drop if drop is not None else Path(path).stem, dtype=object)}
    cols.update({k: np.full(n, float(v)) for k, v in (("d", d), *conditions.items())})
    cols["t"] = np.asarray(t[first:], float)
    cols["z"] = depth[first:]
    if group is not None:
        cols["group"] = np.full(n, group, dtype=object)
    return cols


def _intruder_rows(path, f, intruder):
    """(timestep, the intruder's vertical position [m], the line of its row) of each
    snapshot of an open dump file f, in order."""
    line_no = 0

    def read():
        nonlocal line_no
        line_no += 1
        text = f.readline()
        if not text:
            raise DataError(f"{_where(path, f'line {line_no}')}: the file ends inside a snapshot")
        return text.strip()

    def number(text, what, kind=int):
        try:
            return kind(text.split()[0])
        except (ValueError, IndexError):
            raise DataError(f"{_where(path, f'line {line_no}')}: {text!r} is not {what}") from None

    while True:
        line_no += 1
        text = f.readline()
        if not text:
            return
        if not text.strip():
            continue
        if not text.startswith("ITEM: TIMESTEP"):
            raise DataError(f"{_where(path, f'line {line_no}')}: {text.strip()[:60]!r} where a snapshot should "
                            "begin ('ITEM: TIMESTEP')")
        step = number(read(), "a timestep (a whole number)")
        if not read().startswith("ITEM: NUMBER OF ATOMS"):
            raise DataError(f"{_where(path, f'line {line_no}')}: expected 'ITEM: NUMBER OF ATOMS'")
        count = number(read(), "a number of atoms (a whole number)")
        header = read()
        if not header.startswith("ITEM: BOX BOUNDS"):
            raise DataError(f"{_where(path, f'line {line_no}')}: expected 'ITEM: BOX BOUNDS'")
        zlo, zhi = None, None
        for axis in range(3):
            bounds = read().split()
            if axis == 2:
                try:
                    zlo, zhi = float(bounds[0]), float(bounds[1])
                except (ValueError, IndexError):
                    raise DataError(f"{_where(path, f'line {line_no}')}: {' '.join(bounds)!r} are not the box's "
                                    "z bounds") from None
        atoms = read()
        if not atoms.startswith("ITEM: ATOMS"):
            raise DataError(f"{_where(path, f'line {line_no}')}: expected 'ITEM: ATOMS' and its columns")
        names = atoms.split()[2:]
        z_name = next((c for c in Z_COLUMNS if c in names), None)
        if "id" not in names or z_name is None:
            raise DataError(f"{_where(path, f'line {line_no}')}: the ATOMS columns {names} lack 'id' or a vertical "
                            f"position (one of {', '.join(Z_COLUMNS)}); dump them with 'dump custom ... id z'")
        i_id, i_z = names.index("id"), names.index(z_name)
        found = None
        for _ in range(count):
            fields = read().split()
            if len(fields) != len(names):
                raise DataError(f"{_where(path, f'line {line_no}')}: {len(fields)} values for the "
                                f"{len(names)} ATOMS columns")
            if fields[i_id] == str(intruder):
                try:
                    z = float(fields[i_z])
                except ValueError:
                    raise DataError(f"{_where(path, f'line {line_no}', z_name)}: {fields[i_z]!r} is not a "
                                    "number") from None
                found = (zlo + z * (zhi - zlo) if z_name == "zs" else z), line_no
        if found is None:
            raise DataError(f"{_where(path, f'line {line_no}')}: the snapshot of timestep {step} has no atom of id "
                            f"{intruder} (the intruder)")
        yield step, *found
