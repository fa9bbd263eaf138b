"""The apparatus limits of `jaxpen.plan` and the grid of candidate drops within them."""

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np


class _LimitFields(NamedTuple):
    spheres: tuple[tuple[float, float], ...]
    h: tuple[float, float]
    omega: tuple[float, float]
    bed: tuple[float, float] | None
    chi_margin: float
    grid: tuple[int, int]
    g: float
    bed_depth: float | None


class Limits(_LimitFields):
    """The drops an apparatus can make, from which `jaxpen.plan` chooses: a grid of
    candidates (every sphere x log-spaced heights x evenly spaced spins) on one bed.

    Each attribute is also an argument of the same name, checked and converted
    when the limits are made.

    Attributes:
        spheres: the available spheres, (d [m], rho [kg/m^3]) pairs, each > 0.
        h: (min, max) drop height [m], min > 0; min = max for one height.
        omega: (min, max) spin [rad/s], min >= 0 (the sense of rotation does not
            matter); (0, 0) for drops without spin.
        bed: (rho_g [kg/m^3], phi [1]) of the granular bed, rho_g > 0 and
            0 < phi < 1; None (planning on a fit): the bed of the fit's group.
        chi_margin: a drop is valid only if |chi(nu)| <= chi_margin [1], in (0, 1).
        grid: (heights, spins) [1], the number of each in the candidate grid per
            sphere, each >= 1.
        g: gravitational acceleration [m/s^2], > 0.
        bed_depth: the depth of the bed [m], its floor below the free surface,
            > 0: a drop whose model depth reaches it is not valid (the model is
            that of an unbounded bed); None: no floor.

    Raises:
        ValueError: for a limit out of its range (an empty or negative range, no
            sphere, a bed with phi outside (0, 1), ...), naming it.
    """

    __slots__ = ()

    def __new__(cls, spheres: Sequence[tuple[float, float]], h: tuple[float, float], omega: tuple[float, float],
                bed: tuple[float, float] | None = None, chi_margin: float = 0.9, grid: tuple[int, int] = (16, 11),
                g: float = 9.81, bed_depth: float | None = None):
        if not 0 < chi_margin < 1:
            raise ValueError(f"Limits: chi_margin = {chi_margin!r} must be in (0, 1)")
        counts = tuple(int(k) for k in grid)
        if len(counts) != 2 or min(counts) < 1:
            raise ValueError(f"Limits: grid = {counts!r} must be two counts >= 1 (heights, spins)")
        if not (math.isfinite(g) and g > 0):
            raise ValueError(f"Limits: g = {g!r} must be a positive acceleration [m/s^2]")
        if bed_depth is not None and not (math.isfinite(bed_depth) and bed_depth > 0):
            raise ValueError(f"Limits: bed_depth = {bed_depth!r} must be a positive depth [m] (or None: no floor)")
        return super().__new__(cls, _spheres(spheres), _range("h", h, positive=True),
                               _range("omega", omega, positive=False), None if bed is None else _bed(bed),
                               float(chi_margin), counts, float(g), None if bed_depth is None else float(bed_depth))

    def candidates(self, group: str) -> dict[str, np.ndarray]:
        """Columns of the candidate grid for `group` (the bed must be set).

        Every sphere at every height (log-spaced over `h`) and every spin (evenly
        spaced over `omega`), `grid` giving the number of each, on the bed `bed`.

        Args:
            group (str): the group the candidate drops join (the group column).

        Returns:
            columns (dict[str, numpy.ndarray]): {"group", "d" [m], "rho" [kg/m^3],
                "rho_g" [kg/m^3], "phi" [1], "h" [m], "omega" [rad/s], "g"
                [m/s^2]}, each of length (spheres x heights x spins).

        Raises:
            TypeError: when `bed` is None (not set).
        """
        n_h, n_w = self.grid
        h, omega = self.h, self.omega
        hs = np.geomspace(*h, n_h) if h[1] > h[0] else np.array([h[0]])
        ws = np.linspace(*omega, n_w) if omega[1] > omega[0] else np.array([omega[0]])
        a = np.array([(d, rho, hh, w) for d, rho in self.spheres for hh in hs for w in ws], float)
        m = a.shape[0]
        return {"group": np.array([group] * m, dtype=object), "d": a[:, 0], "rho": a[:, 1],
                "rho_g": np.full(m, self.bed[0]), "phi": np.full(m, self.bed[1]), "h": a[:, 2], "omega": a[:, 3],
                "g": np.full(m, self.g)}


def bed_of(existing, group):
    """The one bed (rho_g, phi) of `group`'s drops in the Dataset `existing`."""
    if existing is None:
        raise ValueError("plan: give Limits(bed=(rho_g [kg/m^3], phi)) of the granular bed")
    c = existing.columns
    sel = existing.group == group
    beds = sorted(set(zip(c["rho_g"][sel].tolist(), c["phi"][sel].tolist())))
    if len(beds) != 1:
        raise ValueError(f"plan: group {group!r} has {len(beds)} beds (rho_g, phi) {beds}; give Limits(bed=)")
    return beds[0]


def _range(name, r, *, positive):
    try:
        lo, hi = (float(v) for v in r)
    except (TypeError, ValueError):
        raise ValueError(f"Limits: {name} must be a (min, max) pair of numbers, got {r!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"Limits: {name} = ({lo:g}, {hi:g}) must be finite")
    if lo > hi:
        raise ValueError(f"Limits: {name} = ({lo:g}, {hi:g}) is an empty range (min > max)")
    if positive and lo <= 0:
        raise ValueError(f"Limits: {name} = ({lo:g}, {hi:g}) must be > 0")
    if not positive and lo < 0:
        raise ValueError(f"Limits: {name} = ({lo:g}, {hi:g}) must be >= 0 (the sense of rotation does not matter)")
    return lo, hi


def _spheres(spheres):
    try:
        out = tuple((float(d), float(rho)) for d, rho in spheres)
    except (TypeError, ValueError):
        raise ValueError(f"Limits: spheres must be (d [m], rho [kg/m^3]) pairs, got {spheres!r}") from None
    if not out:
        raise ValueError("Limits: spheres is empty; give at least one (d [m], rho [kg/m^3]) pair")
    for d, rho in out:
        if not (d > 0 and rho > 0 and math.isfinite(d) and math.isfinite(rho)):
            raise ValueError(f"Limits: sphere (d = {d:g} m, rho = {rho:g} kg/m^3) must have d > 0 and rho > 0")
    return out


def _bed(bed):
    try:
        rho_g, phi = (float(v) for v in bed)
    except (TypeError, ValueError):
        raise ValueError(f"Limits: bed must be (rho_g [kg/m^3], phi), got {bed!r}") from None
    if not (rho_g > 0 and 0 < phi < 1 and math.isfinite(rho_g)):
        raise ValueError(f"Limits: bed (rho_g = {rho_g:g}, phi = {phi:g}) needs rho_g > 0 and 0 < phi < 1")
    return rho_g, phi
