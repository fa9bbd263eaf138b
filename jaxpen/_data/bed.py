"""The bed's own limits in a data set: its floor (the optional ``bed_depth`` column)
and its side walls (``container_d``).

The model is that of an unbounded bed. A measured depth at or past the floor is
refused: the sphere stopped on the bottom. A container narrower than five sphere
diameters is warned of: side walls that close reduce the depth (Seguin, Bertho and
Gondret 2008, Phys. Rev. E 78, 010301; Nelson et al. 2008, Phys. Rev. Lett. 101,
068001), which the paper takes as free of confinement only from D/d = 5 on.

numpy only, as the rest of the data layer.
"""

import numpy as np

from .values import DataError, _where

WALLS = 5.0  # container_d / d below this: the side walls reduce the depth


class ConfinementWarning(UserWarning):
    """Drops of a data set in a container narrower than `WALLS` sphere diameters,
    whose side walls reduce the depth below that of the unbounded bed the model
    describes. Warned by `load_csv` and `Dataset.from_columns`, and kept with the
    data set's other warnings (`Dataset.warnings`, `FitResult.warnings`)."""


def bed_notes(source, columns, lines, row_kind):
    """The confinement warnings (messages) of a data set's numeric columns (SI units,
    `Dataset.columns`); raises DataError, naming the first row, for a container no
    wider than its sphere or a measured depth at or past the bed's floor."""
    d, floor, wall, delta = (columns.get(k) for k in ("d", "bed_depth", "container_d", "delta"))
    where = lambda i, c: _where(source, f"{row_kind} {lines[i]}", c)
    if wall is not None and (d >= wall).any():
        i = int(np.argmax(d >= wall))
        raise DataError(f"{where(i, 'container_d')}: container_d = {wall[i]:g} m is not wider than the sphere "
                        f"(d = {d[i]:g} m)")
    if floor is not None and delta is not None and (delta >= floor).any():
        hit = delta >= floor
        i = int(np.argmax(hit))
        raise DataError(f"{where(i, 'delta')}: delta = {delta[i]:g} m reaches the bed's floor (bed_depth = "
                        f"{floor[i]:g} m), as {int(hit.sum())} of the {len(hit)} rows do: the sphere stopped on the "
                        "bottom, where the model of an unbounded bed does not hold; leave such rows out or check "
                        "the two columns' units")
    if wall is None:
        return []
    narrow = wall / d < WALLS
    if not narrow.any():
        return []
    i = int(np.argmax(narrow))
    return [f"{where(i, 'container_d')}: container_d / d = {wall[i] / d[i]:.3g} < {WALLS:g} in {int(narrow.sum())} "
            f"of the {len(d)} rows: side walls that close reduce the depth (Seguin, Bertho and Gondret 2008, Phys. "
            "Rev. E 78, 010301; Nelson et al. 2008, Phys. Rev. Lett. 101, 068001), which the model of an unbounded "
            "bed leaves out: the fitted Kz0 (and Kv) of these drops absorb the walls"]
