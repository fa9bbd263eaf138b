"""Plausibility: values that a data set may hold (valid numbers, the model takes
them) but that are unlikely in SI units, most likely a column given in another
unit (mm, cm, g/cm^3, rpm).

`PLAUSIBLE` is the table of plausible SI ranges, one row per quantity of a drop,
with the reason for each range; `UNITS` the units a column may have been given in
by mistake; `plausibility` judges the columns of a data set on them, on two
columns given in each other's place, and on spins written in rpm, and words the
warning of each implausible column (`load_csv` and `Dataset.from_columns` warn it as
a `UnitWarning` and keep it in `Dataset.warnings`). `DELTA_D_PUBLISHED` and
`V_CALIBRATED` bound the drops the model was made for; `validity` words the
warnings of a design (`jaxpen.design_height`, `design_spin`) far beyond them.

numpy and the standard library only, as the CSV reader.
"""

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from .checks import at_index


class Plausible(NamedTuple):
    """One row of `PLAUSIBLE`: a quantity of a drop, the range it plausibly takes in
    SI units, and the column whose unit a value outside it puts in doubt.

    column: the column a warning names (the suspect unit's); name: the quantity's
    short name ("d", "delta / d", "nu"); what: the quantity as a message's "rows
    with ..." names it; uses: the columns it is computed from; of: the quantity
    from the columns (a function of a dict of float arrays); lo, hi: the plausible
    range [lo, hi] (SI; lo may be 0); lo_text, hi_text: its ends as messages write
    them; text: the range as messages write it."""

    column: str
    name: str
    what: str
    uses: tuple
    of: Callable
    lo: float
    hi: float
    lo_text: str
    hi_text: str
    text: str


# The drops the model was made for. Published impact experiments into dry,
# cohesionless grains stop within about 10 diameters (delta / d from ~0.1: Uehara et
# al. 2003, Ambroso et al. 2005, Katsuragi & Durian 2007, Goldman & Umbanhowar 2008;
# 0.13 to 5 in Carvalho et al. 2024, the shipped example). Deeper stops are seen only
# in beds so light that the friction stops growing with depth (Pacheco-Vazquez et al.
# 2011), which the model's depth-linear friction does not describe. Its drag law was
# calibrated at impact speeds of 0.2 to 6.5 m/s (Carvalho et al. 2024).
DELTA_D_PUBLISHED = 10.0
V_CALIBRATED = 6.5  # m/s
# "Far outside" is beyond twice the top of a published range: the margin of the nu
# row of `PLAUSIBLE` (30 against the DEM's 14.2).
MARGIN = 2.0


def _nu(c):
    """nu = |omega| d / sqrt(2 g h), 0 for a drop laid on the bed (h = 0 needs omega = 0)."""
    v = np.sqrt(2 * c["g"] * c["h"])
    return np.divide(np.abs(c["omega"]) * c["d"], v, out=np.zeros_like(v), where=v > 0)


# The plausible range of each quantity of a drop, SI. A value outside is valid (the
# model takes it) but more likely a unit slip than a real drop, so it warns
# (`UnitWarning`), naming the column, how many rows, and the units of `UNITS` under
# which the whole column would be plausible. Each range holds the shipped example
# (in brackets) and every data set of the test suite with room to spare, and is
# narrow enough that the unit slip it guards against lands outside it:
PLAUSIBLE = {p.name: p for p in (
    # a lab sphere: a 0.2 mm bead to a 0.5 m boulder [15 to 80 mm]; one given in cm or
    # mm reads as 1 "m" and more for any sphere above 5 mm (cm) or 0.5 mm (mm)
    Plausible("d", "d", "d", ("d",), lambda c: c["d"],
              2e-4, 0.5, "0.2 mm", "0.5 m", "from 0.2 mm to 0.5 m"),
    # from a hollow or foam sphere (a table-tennis ball is 80 kg/m^3) to above osmium
    # (22,590) [1150 to 14,920]; g/cm^3 gives at most 22.6, below the lower end
    Plausible("rho", "rho", "rho", ("rho",), lambda c: c["rho"],
              50.0, 25e3, "50 kg/m^3", "25000 kg/m^3", "from 50 to 25000 kg/m^3"),
    Plausible("rho_g", "rho_g", "rho_g", ("rho_g",), lambda c: c["rho_g"],
              50.0, 25e3, "50 kg/m^3", "25000 kg/m^3", "from 50 to 25000 kg/m^3"),
    # a bed of grains packs between random loose (~0.55, Onoda & Liniger 1990) and
    # random close packing (~0.64) [0.554, 0.6]; no packing of equal spheres exceeds
    # pi / sqrt(18) = 0.74 (Kepler), and only cohesive powders, not the cohesionless
    # bed of the model, hold below about half random loose packing. A depth or a
    # height in this column (phi = 0.032) lands far outside
    Plausible("phi", "phi", "phi", ("phi",), lambda c: c["phi"],
              0.3, 0.74, "0.3", "0.74", "from 0.3 to 0.74"),
    # a drop tower's height at most [2 mm to 2.17 m]; cm or mm puts any drop above
    # 10 cm (cm) or 1 cm (mm) above it
    Plausible("h", "h", "h", ("h",), lambda c: c["h"],
              0.0, 10.0, "0 m", "10 m", "from 0 to 10 m"),
    # a depth one can measure, below 1 m of bed [7 to 101 mm]; in mm any depth above
    # 1 mm is above 1 "m"
    Plausible("delta", "delta", "delta", ("delta",), lambda c: c["delta"],
              1e-5, 1.0, "10 um", "1 m", "from 10 um to 1 m"),
    # a depth of 1 % of a diameter to MARGIN x DELTA_D_PUBLISHED = 20 diameters [0.13
    # to 5]: a depth and a diameter given in different units where each alone looks
    # plausible (delta in cm: 10 x), or a depth from another column
    Plausible("delta", "delta / d", "delta / d", ("delta", "d"), lambda c: c["delta"] / c["d"],
              0.01, MARGIN * DELTA_D_PUBLISHED, "0.01", "20", "from 0.01 to 20"),
    # an uncertainty of 0.01 % to 100 % of the depth [1 % to 10 %]; sigma in mm with
    # delta in m reads 1000 times too large
    Plausible("sigma", "sigma / delta", "sigma / delta", ("sigma", "delta"), lambda c: c["sigma"] / c["delta"],
              1e-4, 1.0, "1e-4", "1", "from 1e-4 to 1"),
    # a sphere's surface moving at most 30 m/s about its centre [3.1 m/s]
    Plausible("omega", "rim speed", "the rim speed |omega| d / 2", ("omega", "d"),
              lambda c: np.abs(c["omega"]) * c["d"] / 2, 0.0, 30.0, "0 m/s", "30 m/s", "up to 30 m/s"),
    # the spin ratio: up to 3.3 in the experiments and 14.2 in the DEM (Carvalho et
    # al. 2024, 2023), the published spinning impacts the spin laws were fitted to
    # [up to 14.2]; rpm reads 60 / (2 pi) = 9.5 times too large, which takes a drop
    # of nu > 3.1 above 30 (`_rpm_like` catches the spins of slower drops)
    Plausible("omega", "nu", "nu = |omega| d / sqrt(2 g h)", ("omega", "d", "h", "g"), _nu,
              0.0, 30.0, "0", "30", "up to 30"),
)}
# The units a column may have been given in by mistake: (name, factor to SI). Only
# those that bring an implausible value into range are tried: lengths too large
# (cm, mm), densities too small (g/cm^3), spins too large (rpm).
# phi, a fraction, has none: a value far outside its range is another column's.
_LENGTH = (("cm", 1e-2), ("mm", 1e-3))
UNITS = {"d": _LENGTH, "rho": (("g/cm^3", 1e3),), "rho_g": (("g/cm^3", 1e3),), "phi": (), "h": _LENGTH,
         "delta": _LENGTH, "sigma": _LENGTH, "omega": (("rpm", 2 * math.pi / 60),)}
SI_UNITS = {"d": "m", "rho": "kg/m^3", "rho_g": "kg/m^3", "phi": "1", "h": "m", "delta": "m", "sigma": "m",
            "omega": "rad/s"}
_CONVERT = {"rpm": " (rad/s = rpm x 2 pi / 60)", "g/cm^3": " (kg/m^3 = g/cm^3 x 1000)"}


def _holds(p, c):
    """Rows where quantity p of columns c is plausible (a NaN one counts as plausible)."""
    with np.errstate(all="ignore"):  # a huge value may overflow: it is then implausible
        q = p.of(c)
        return ~((q < p.lo) | (q > p.hi))


def _outside(p, q_bad):
    """"above 10 m", "below 0.2 mm" or "outside 0.01 to 100" for the implausible values q_bad."""
    hi, lo = bool((q_bad > p.hi).any()), bool((q_bad < p.lo).any())
    side = f"outside {p.lo_text} to {p.hi_text}" if hi and lo else (f"above {p.hi_text}" if hi
                                                                    else f"below {p.lo_text}")
    return side if p.name == p.column else f"with {p.what} {side}"


def _fixed_by(columns, col, checks, rows):
    """The units of `UNITS` under which every quantity of `checks` is plausible in
    the selected rows, with column `col` given in that unit."""
    names = []
    for name, factor in UNITS[col]:
        with np.errstate(over="ignore"):  # a huge value in another unit: inf, implausible
            scaled = {**columns, col: columns[col] * factor}
        if all(_holds(p, scaled)[rows].all() for p in checks):
            names.append(name)
    return names


def _swapped(columns, col):
    """The column (of `UNITS`) whose values, exchanged with those of `col`, make every
    quantity that reads either plausible in every row; None if there is none."""
    for other in UNITS:
        if other == col or columns.get(other) is None:
            continue
        checks = [p for p in PLAUSIBLE.values() if {col, other} & set(p.uses)
                  and all(columns.get(u) is not None for u in p.uses)]
        exchanged = {**columns, col: columns[other], other: columns[col]}
        if all(_holds(p, exchanged).all() for p in checks):
            return other
    return None


RPM = 60 / (2 * math.pi)  # rpm in 1 rad/s
# The chance below which round spins in rpm are not taken for an accident: the
# 0.001 quantile, as jaxpen's other tests of a data set against chance.
FALSE_ALARM = 1e-3


def _round(x):
    """x to 3 significant digits."""
    return float(f"{x:.2e}")


def round_in_rpm(x):
    """(match, chance) for one spin x > 0 as written: match, x = u x 60 / (2 pi) with
    u of at most 3 significant digits (2 rad/s written in rpm: 19.0986) while x is
    not itself that round, within half a unit of x's last written digit (its
    shortest repr); chance, the probability 2 tol / step that a spin measured in
    rad/s, not converted, lands that close to such a u (step: the spacing of
    3-digit numbers at u). A spin whose rad/s value u is subnormal (or 0) has no
    3 significant digits to be round in: no match."""
    u = x / RPM
    if u < np.finfo(float).tiny:
        return False, 1.0
    mantissa, exp = np.format_float_scientific(x, unique=True, trim="-").split("e")
    tol = 0.5 * 10.0 ** (int(exp) - len(mantissa.replace(".", "")) + 1) / RPM + 4 * np.spacing(u)
    chance = min(1.0, 2 * tol / 10.0 ** (math.floor(math.log10(u)) - 2))
    return _round(x) != x and abs(u - _round(u)) <= tol, chance


def _rpm_like(omega):
    """(chance, the rad/s values) when every distinct nonzero spin |omega| matches
    `round_in_rpm` and the product of their chances, the probability of that by
    accident, is below `FALSE_ALARM`; else None. (Round rpm values, 100 or 300 rpm,
    read as round rad/s: only the nu row of `PLAUSIBLE` can tell those.)"""
    w = np.unique(np.abs(omega[omega != 0]))
    chance = 1.0
    for x in w:
        match, p = round_in_rpm(float(x))
        if not match:
            return None
        chance *= p
    return (chance, [_round(x / RPM) for x in w]) if w.size and chance < FALSE_ALARM else None


def plausibility(columns, n):
    """The implausible columns of a data set: [(column, first row (0-based), text)],
    at most one per column, in the order of `UNITS`. columns: the float arrays of a
    `Dataset` (None for an absent column); n: the number of rows.

    A column is judged on every `PLAUSIBLE` quantity it is the suspect of; a
    quantity computed from another column that was itself found implausible is
    left out (one unit slip, one warning). The text says how many rows lie outside,
    the plausible range, and the units of `UNITS` under which the whole column is
    plausible, or the column whose values it looks swapped with (`_swapped`; one
    warning for the two), or that none is. Spins that are all round rad/s values
    written in rpm (`_rpm_like`) warn too, where omega is otherwise plausible."""
    out, suspect = [], set()
    for col, units in UNITS.items():
        checks = [p for p in PLAUSIBLE.values() if p.column == col and all(columns.get(u) is not None for u in p.uses)
                  and not (set(p.uses) - {col}) & suspect]
        if not checks or col in suspect:
            continue
        bad = [~_holds(p, columns) for p in checks]
        rows = np.logical_or.reduce(bad)
        if not rows.any():
            continue
        suspect.add(col)
        failed = [(p, b) for p, b in zip(checks, bad) if b.any()]
        with np.errstate(all="ignore"):
            what = " or ".join(_outside(p, p.of(columns)[b]) for p, b in failed)
        ranges = ", ".join(f"{p.name} {p.text}" for p, _ in failed)

        whole, alone = _fixed_by(columns, col, checks, np.ones(n, bool)), _fixed_by(columns, col, checks, rows)
        other = None if whole else _swapped(columns, col)
        si = SI_UNITS[col]
        if whole:
            advice = (f"the whole column is plausible in {' or '.join(whole)}: give {col} in {si}"
                      + "".join(_CONVERT.get(u, "") for u in whole))
        elif other:
            suspect.add(other)
            advice = (f"columns {col!r} and {other!r} look swapped: exchanged, every value of both is plausible "
                      "(check the order of the header and of the values)")
        elif alone:
            advice = (f"no one unit makes the whole column plausible, but these rows alone are plausible in "
                      f"{' or '.join(alone)}: check the units of {col} (expected in {si})")
        elif units:
            advice = (f"no unit ({', '.join(u for u, _ in units)}) makes them plausible: check these values "
                      f"({col} in {si})")
        else:
            advice = "check these values"
        k = int(rows.sum())
        out.append((col, int(np.argmax(rows)), f"({k} of {n} rows {what}; plausible: {ranges}); {advice}"))
    rpm = None if "omega" in suspect else _rpm_like(columns["omega"])
    if rpm:
        chance, u = rpm
        spins = columns["omega"] != 0
        shown = ", ".join(f"{v:g}" for v in u[:6]) + (", ..." if len(u) > 6 else "")
        out.append(("omega", int(np.argmax(spins)),
                    f"({int(spins.sum())} of {n} rows spin; every spin is a round number of rad/s written in rpm: "
                    f"{shown} rad/s x 60 / (2 pi), a pattern spins measured in rad/s show with probability "
                    f"{chance:.0e}); the column reads as rpm: give omega in rad/s (rad/s = rpm x 2 pi / 60)"))
    return out


def fmt_len(m):
    """A length [m] in mm, readably (as the messages of jaxpen's designs give it)."""
    return "nan" if not np.isfinite(m) else f"{1e3 * m:.6g} mm"


def fmt_h(m):
    """A height [m]: in mm below 1 m."""
    return f"{1e3 * m:.6g} mm" if abs(m) < 1 else f"{m:.6g} m"


# Far outside the model's validity: a depth beyond twice the ~10 diameters where
# published impact experiments stop, an impact speed beyond twice the 6.5 m/s the
# drag law was calibrated at, or a spin ratio beyond the plausible nu (30, twice the
# DEM's 14.2, the largest of a published spinning drop).
DEPTH_LIMIT = MARGIN * DELTA_D_PUBLISHED  # delta / d
SPEED_LIMIT = MARGIN * V_CALIBRATED  # m/s
NU_LIMIT = PLAUSIBLE["nu"].hi


def validity(kind, r, named, reach=True):
    """The warnings of a concrete design r of `jaxpen.design_height` (kind "height")
    or `design_spin` ("spin") (a `Design`; named: its arguments by name,
    broadcastable to r's shape): each designed drop (status 0) whose depth
    (the target) exceeds DEPTH_LIMIT = 20 diameters, whose impact speed sqrt(2 g h)
    exceeds SPEED_LIMIT = 13 m/s, or whose |nu| exceeds NU_LIMIT = 30, and, with
    reach, a reachable range whose top lies beyond DEPTH_LIMIT diameters (the
    linear law's range runs to C nu = 1 - 1e-3, metres deep). One message per
    criterion, naming the first such drop and how many there are."""
    status = np.asarray(r.status)
    shape = status.shape

    def arg(k):
        return np.broadcast_to(np.asarray(named[k], dtype=float), shape)

    d, ok = arg("d"), status == 0
    h = np.asarray(r.value) if kind == "height" else arg("h")
    with np.errstate(invalid="ignore"):
        speed = np.sqrt(2 * arg("g") * h)
    out = []

    def note(mask, text, tail="; outside the model's validity the design is not a prediction"):
        if mask.any():
            i = int(np.flatnonzero(mask)[0])
            many = f" ({int(mask.sum())} of {mask.size} designs)" if mask.size > 1 else ""
            out.append(f"design_{kind}{at_index(status, i)}: {text(np.unravel_index(i, shape))}{many}{tail}")

    limit = f"{DEPTH_LIMIT:g} d, twice the ~{DELTA_D_PUBLISHED:g} d where published impact experiments stop"
    note(ok & (arg("target") > DEPTH_LIMIT * d), lambda i: (
        f"the designed depth {fmt_len(arg('target')[i])} is {arg('target')[i] / d[i]:.3g} sphere diameters "
        f"(d = {fmt_len(d[i])}), beyond {limit}"))
    note(ok & (speed > SPEED_LIMIT), lambda i: (
        f"the designed drop hits at sqrt(2 g h) = {speed[i]:.3g} m/s (h = {fmt_h(h[i])}), beyond "
        f"{SPEED_LIMIT:g} m/s, twice the top of the impact speeds the drag law was calibrated at "
        f"({V_CALIBRATED:g} m/s)"))
    note(ok & (np.abs(np.asarray(r.nu)) > NU_LIMIT), lambda i: (
        f"the designed drop spins at nu = {float(np.asarray(r.nu)[i]):.3g}, beyond {NU_LIMIT:g}, twice the "
        "largest spin ratio of a published drop (14.2)"))
    if reach:
        top = np.asarray(r.reach_hi)
        note(np.isfinite(top) & (top > DEPTH_LIMIT * d), lambda i: (
            f"the reachable range runs to {fmt_len(top[i])} ({top[i] / d[i]:.3g} d), far outside the model's "
            f"validity: depths beyond {fmt_len(DEPTH_LIMIT * d[i])} ({limit}) are not predictions"), tail="")
    return tuple(out)
