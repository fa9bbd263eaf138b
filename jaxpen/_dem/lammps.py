"""Drops simulated by LAMMPS: a bed of settled grains, and a sphere dropped into it.

Each step writes its LAMMPS input deck into its folder and runs ``lmp`` on it, so
that anyone can rerun it by hand (``lmp -in bed.in``). The grains are Hertz-Mindlin
spheres (LAMMPS' ``granular`` pair style), in a cylinder with a floor (a granular
region wall), under gravity; SI units throughout.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .._data.lammps import read_lammps_dump
from .._files.io import write_csv, write_text

PHI_GUESS = 0.6  # the settled packing that sizes the number of grains for a depth
LOOSE = 0.15  # the packing of the grains as they are placed, before they fall
STEPS_PER_CONTACT = 8  # time steps per Rayleigh time of the smallest grain (a collision at 1 m/s lasts about 20)
G = 9.81  # gravity [m/s^2] of a bed as it settles


@dataclass(frozen=True)
class Grains:
    """The grains of a bed and their contacts.

    Attributes:
        d: the mean grain diameter [m].
        spread: the polydispersity: diameters uniform in d (1 - spread, 1 + spread).
        rho: the grain density [kg/m^3].
        friction: the sliding friction coefficient of every contact (grain-grain,
            grain-wall and grain-sphere).
        restitution: the normal coefficient of restitution of every contact.
        youngs: Young's modulus [Pa] of grains, walls and sphere. Softer than glass
            (about 6e10 Pa), as DEM studies of impact use, so that the time step,
            which goes as youngs^(-1/2), stays long; the depth hardly depends on it
            where the contacts' overlaps stay small against the grain size.
        poisson: Poisson's ratio (dimensionless).
        rolling: the rolling-resistance coefficient mu_r (dimensionless; LAMMPS'
            ``rolling sds``): 0 for none. Rolling resistance stands for the
            grains' angularity; it loosens a settled bed (measured on a bed of
            about 1,000 grains with friction 0.9: phi = 0.61 without it, 0.58 at
            0.3 and 0.55 at 0.6).
        rolling_stiffness: the rolling spring of ``rolling sds`` [N/m] (its
            damping is 0): of the order of the grains' normal contact stiffness
            under the bed's weight (2 E* sqrt(R* overlap), about 10^2 N/m for the
            defaults).
    """

    d: float = 2.5e-3
    spread: float = 0.1
    rho: float = 2600.0
    friction: float = 0.5
    restitution: float = 0.5
    youngs: float = 5e6
    poisson: float = 0.3
    rolling: float = 0.0
    rolling_stiffness: float = 100.0

    def __post_init__(self):
        checks = {"d": (self.d > 0, "> 0 m"), "spread": (0 <= self.spread < 1, "in [0, 1)"),
                  "rho": (self.rho > 0, "> 0 kg/m^3"), "friction": (self.friction >= 0, ">= 0"),
                  "restitution": (0 < self.restitution <= 1, "in (0, 1]"), "youngs": (self.youngs > 0, "> 0 Pa"),
                  "poisson": (-1 < self.poisson < 0.5, "in (-1, 0.5)"), "rolling": (self.rolling >= 0, ">= 0"),
                  "rolling_stiffness": (self.rolling_stiffness > 0, "> 0 N/m")}
        for name, (ok, valid) in checks.items():
            v = getattr(self, name)
            if not (math.isfinite(v) and ok):
                raise ValueError(f"Grains.{name} must be {valid}, got {v!r}")

    def timestep(self):
        """The time step [s]: the Rayleigh time of the smallest grain over
        `STEPS_PER_CONTACT`."""
        shear = self.youngs / (2.0 * (1.0 + self.poisson))
        r_min = 0.5 * self.d * (1.0 - self.spread)
        rayleigh = math.pi * r_min * math.sqrt(self.rho / shear) / (0.1631 * self.poisson + 0.8766)
        return rayleigh / STEPS_PER_CONTACT

    def _contact(self):
        """The contact model, as LAMMPS' pair_coeff and wall/gran/region take it."""
        rolling = f" rolling sds {self.rolling_stiffness:.17g} 0 {self.rolling:.17g}" if self.rolling else ""
        return (f"hertz/material {self.youngs:.17g} {self.restitution:.17g} {self.poisson:.17g} "
                f"tangential mindlin NULL 1.0 {self.friction:.17g} damping coeff_restitution{rolling}")


@dataclass(frozen=True)
class Bed:
    """A settled bed, saved in its folder (``bed.json``, ``bed.data`` and the deck
    ``bed.in`` that made it), for any number of drops.

    Attributes:
        folder: its folder.
        grains: its `Grains`.
        container_d: the container's inner diameter [m].
        n_grains: the number of grains.
        surface: the height of its free surface above the floor [m]: the mean top
            of the grains in its top layer (those whose top lies within one mean
            grain diameter of the highest).
        phi: its packing fraction (dimensionless), measured away from the floor,
            the side wall and the surface (each by two grain diameters): the
            volume of the grains whose centres lie there over the volume there.
        seed: the seed of the grains' places and sizes.
    """

    folder: Path
    grains: Grains
    container_d: float
    n_grains: int
    surface: float
    phi: float
    seed: int

    @property
    def bed_depth(self) -> float:
        """The bed's depth [m]: its surface above the floor."""
        return self.surface

    @classmethod
    def load(cls, folder: str | os.PathLike) -> Bed:
        """The bed that `make_bed` saved in `folder`."""
        d = json.loads((Path(folder) / "bed.json").read_text())
        return cls(Path(folder), Grains(**d.pop("grains")), **d)


def lmp_command():
    """The ``lmp`` executable of this environment (or of PATH), and its environment
    with the folder of the mpich wheel's ``libmpi.so.12`` on the library path."""
    bindir = Path(sys.executable).parent
    exe = shutil.which("lmp", path=str(bindir)) or shutil.which("lmp")
    if exe is None:
        raise RuntimeError("jaxpen.dem needs LAMMPS (its lmp executable): pip install 'jaxpen[dem]'")
    env = dict(os.environ)
    lib = Path(exe).resolve().parent.parent / "lib"
    env["LD_LIBRARY_PATH"] = os.pathsep.join(p for p in (str(lib), env.get("LD_LIBRARY_PATH", "")) if p)
    return exe, env


def _run(folder, deck_name, deck):
    """Writes the deck into `folder` and runs lmp on it there; its log is
    ``<deck>.log``. A failed run raises with the log's last lines."""
    folder = Path(folder)
    write_text(folder / deck_name, deck)
    exe, env = lmp_command()
    log = Path(deck_name).with_suffix(".log").name
    done = subprocess.run([exe, "-in", deck_name, "-log", log, "-screen", "none"], cwd=folder, env=env,
                          capture_output=True, text=True)
    if done.returncode != 0:
        tail = (folder / log).read_text().splitlines()[-15:] if (folder / log).exists() else [done.stderr[-2000:]]
        raise RuntimeError(f"lmp -in {folder / deck_name} failed (exit code {done.returncode}):\n" + "\n".join(tail))


_SETUP = """units si
atom_style sphere
atom_modify map array
boundary m m m
newton off
comm_modify vel yes
"""


def _physics(grains, radius, top, g):
    """The deck's contacts, container and motion, common to a bed and a drop: the
    container a cylinder of `radius` [m] with a floor, open at its top; gravity `g`
    [m/s^2]."""
    return f"""region container cylinder z 0 0 {radius:.17g} 0 {top:.17g} side in units box open 2
pair_style granular
pair_coeff * * {grains._contact()}
fix walls all wall/gran/region granular {grains._contact()} region container
neighbor {0.2 * grains.d:.17g} multi
neigh_modify delay 0
timestep {grains.timestep():.17g}
fix move all nve/sphere
fix gravity all gravity {g:.17g} vector 0 0 -1
"""


def make_bed(folder: str | os.PathLike, *, grains: Grains = Grains(), container_d: float = 0.04,
             depth: float = 0.025, seed: int = 1, settle_time: float = 0.4) -> Bed:
    """Pours grains into a cylinder and lets them settle under gravity.

    The grains are placed at random, without overlaps and at a loose packing,
    in the cylinder up to about 3 depths high, and fall for `settle_time`. Their
    number is that of a bed `depth` deep at a packing of 0.6. The settled bed's
    surface and packing fraction are measured from its grains (see `Bed`).

    Args:
        folder: the bed's folder (created): ``bed.in``, ``bed.log``, ``bed.data``
            (the grains, read by each drop), ``grains.dump`` and ``bed.json``.
        grains: the grains and their contacts.
        container_d: the container's inner diameter [m].
        depth: the bed's intended depth [m] (the surface it reaches is measured).
        seed: the seed of the grains' places and sizes: the same seed gives the
            same bed.
        settle_time: the time the grains fall and settle [s].

    Returns:
        The `Bed`.

    Raises:
        ValueError: for a size that is not positive or a container narrower than
            four grains.
        RuntimeError: where LAMMPS is missing or its run fails (with its log's end).
    """
    for name, v in (("container_d", container_d), ("depth", depth), ("settle_time", settle_time)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"make_bed: {name} must be a positive number [SI], got {v!r}")
    if container_d < 4 * grains.d:
        raise ValueError(f"make_bed: container_d = {container_d:g} m is narrower than four grains "
                         f"(grains.d = {grains.d:g} m)")
    radius, d_max = 0.5 * container_d, grains.d * (1 + grains.spread)
    mean_volume = math.pi / 6 * grains.d ** 3 * (1 + grains.spread ** 2)  # <d^3> of d uniform in d (1 +- spread)
    n = int(round(PHI_GUESS * math.pi * radius ** 2 * depth / mean_volume))
    fill_top = d_max + depth * PHI_GUESS / LOOSE
    top = fill_top + d_max
    steps = int(math.ceil(settle_time / grains.timestep()))
    deck = _SETUP + f"""region box block {-radius - d_max:.17g} {radius + d_max:.17g} \
{-radius - d_max:.17g} {radius + d_max:.17g} 0 {top:.17g} units box
create_box 2 box
region fill cylinder z 0 0 {radius - 0.6 * d_max:.17g} {0.6 * d_max:.17g} {fill_top:.17g} side in units box
create_atoms 1 random {n} {seed} fill overlap {1.02 * d_max:.17g} maxtry 1000
variable size atom {grains.d:.17g}*(1+{grains.spread:.17g}*(2*random(0,1,{seed + 1})-1))
set type 1 diameter v_size
set type 1 density {grains.rho:.17g}
""" + _physics(grains, radius, top, G) + f"""compute ke all ke
thermo_style custom step atoms c_ke
thermo {max(1, steps // 20)}
run {steps}
write_data bed.data
write_dump all custom grains.dump id radius x y z modify format float %.17g
"""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    _run(folder, "bed.in", deck)
    r, x, y, z = _read_grains(folder / "grains.dump")
    if r.size != n:
        raise RuntimeError(f"make_bed: LAMMPS placed {r.size} of {n} grains (the fill region is too small); see "
                           f"{folder / 'bed.log'}")
    surface, phi = _surface_and_phi(r, x, y, z, radius, grains.d)
    bed = Bed(folder, grains, float(container_d), int(n), surface, phi, int(seed))
    write_text(folder / "bed.json", json.dumps({k: v for k, v in asdict(bed).items() if k != "folder"},
                                               indent=1) + "\n")  # asdict: the grains too, as a dict
    return bed


def _read_grains(path):
    """(radius, x, y, z) of the grains in a one-snapshot ``dump custom`` of id radius x y z."""
    a = np.loadtxt(path, skiprows=9, ndmin=2)
    return a[:, 1], a[:, 2], a[:, 3], a[:, 4]


def _surface_and_phi(r, x, y, z, radius, d):
    """The free surface [m] and packing fraction of settled grains (see `Bed`)."""
    tops = z + r
    surface = float(np.mean(tops[tops > tops.max() - d]))
    lo, hi, r_in = 2 * d, surface - 2 * d, radius - 2 * d
    if hi <= lo or r_in <= 0:
        raise ValueError(f"the bed ({surface:.4g} m deep, {2 * radius:.4g} m wide) is too small to measure its "
                         f"packing away from its walls (two grain diameters, {2 * d:.4g} m, from each)")
    inside = (z > lo) & (z < hi) & (np.hypot(x, y) < r_in)
    phi = float(np.sum(4 / 3 * math.pi * r[inside] ** 3) / (math.pi * r_in ** 2 * (hi - lo)))
    return surface, phi


def _first_touch(bed, d):
    """The height [m] of a sphere's centre on the container's axis with its lowest
    point at the bed's surface, or higher, touching the highest grain under it."""
    r, x, y, z = _read_grains(bed.folder / "grains.dump")
    reach2, off2 = (r + 0.5 * d) ** 2, x ** 2 + y ** 2
    under = off2 < reach2
    touch = z[under] + np.sqrt(reach2[under] - off2[under])
    return max(bed.surface + 0.5 * d, float(touch.max()) if under.any() else -math.inf)


def drop(bed: Bed, folder: str | os.PathLike, *, d: float, rho: float, h: float, omega: float = 0.0,
         max_time: float = 0.3, every: float = 2e-4, name: str | None = None, group: str = "dem",
         g: float = G) -> dict:
    """Drops a sphere into a settled bed, and records its descent until it stops.

    The sphere starts on the container's axis, spinning at `omega` about the
    vertical, at the contact: its lowest point at the bed's surface, moving down
    at sqrt(2 g h). Where a grain under it stands higher than the (mean) surface,
    it starts where it first touches that grain, a height s above, moving at
    sqrt(2 g (h - s)) (at rest if h < s): as if dropped from h above the surface.
    Its position is written every `every` seconds of simulated time; the run stops
    once the sphere has moved less than 0.1 % of its diameter in the last 2 ms and
    moves slower than that pace (or at `max_time`).

    Args:
        bed: the `Bed` (`make_bed`, or `Bed.load`).
        folder: the drop's folder (created): ``drop.in``, ``drop.log``,
            ``drop.dump`` (the sphere's frames) and ``trajectory.csv``.
        d: the sphere's diameter [m].
        rho: the sphere's density [kg/m^3].
        h: the drop height [m]: the impact speed is sqrt(2 g h).
        omega: the sphere's spin about the vertical [rad/s].
        max_time: the longest the run goes on [s].
        every: the time between frames [s].
        name: the drop's id (default: the folder's name).
        group: the bed's label in the trajectory (its ``group`` column).
        g: gravity [m/s^2].

    Returns:
        The trajectory's columns (as `jaxpen.read_lammps_dump` gives them: the
        sphere's depth z [m] below the surface from the contact on, at times t [s]
        from its start, 0 where it starts at the surface), also written to
        ``trajectory.csv`` in the trajectory format of `jaxpen.load_trajectories`,
        with the bed's `group` and its measured packing fraction.

    Raises:
        ValueError: for a size, density or time that is not positive, or a
            height that is negative.
        RuntimeError: where LAMMPS is missing or its run fails.
    """
    for key, v in (("d", d), ("rho", rho), ("max_time", max_time), ("every", every), ("g", g)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"drop: {key} must be a positive number [SI], got {v!r}")
    if not (math.isfinite(h) and h >= 0) or not math.isfinite(omega):
        raise ValueError(f"drop: h must be >= 0 m and omega finite, got h = {h!r}, omega = {omega!r}")
    grains, radius = bed.grains, 0.5 * bed.container_d
    dt = grains.timestep()
    centre = _first_touch(bed, d)
    speed = math.sqrt(2 * g * max(h - (centre - bed.surface - 0.5 * d), 0.0))
    top = centre + d
    out_every = max(1, int(round(every / dt)))
    chunk = max(1, int(round(2e-3 / dt)))
    intruder = bed.n_grains + 1
    deck = _SETUP + f"""read_data {Path(os.path.relpath(bed.folder / 'bed.data', Path(folder)))}
change_box all z final 0 {top:.17g} units box
""" + _physics(grains, radius, top, g) + f"""create_atoms 2 single 0 0 {centre:.17g} units box
group sphere type 2
set group sphere diameter {d:.17g}
set group sphere density {rho:.17g}
velocity sphere set 0 0 {-speed:.17g} units box
set group sphere omega 0 0 {omega:.17g}
dump frames sphere custom {out_every} drop.dump id z vz omegaz
dump_modify frames format float %.17g
variable zc equal z[{intruder}]
variable zlast equal ${{zc}}
thermo {chunk}
label chunk
variable k loop {max(1, int(math.ceil(max_time / (chunk * dt))))}
run {chunk}
variable moved equal abs(v_zc-${{zlast}})
variable speed equal abs(vz[{intruder}])
if "${{moved}} < {1e-3 * d:.17g} && ${{speed}} < {1e-3 * d / 2e-3:.17g}" then "jump SELF stopped"
variable zlast delete
variable zlast equal ${{zc}}
next k
jump SELF chunk
label stopped
"""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    _run(folder, "drop.in", deck)
    cols = read_lammps_dump(folder / "drop.dump", intruder=intruder, timestep=dt, surface=bed.surface, d=d,
                            rho=rho, rho_g=grains.rho, phi=bed.phi, h=h, omega=omega, g=g,
                            drop=name or folder.name, group=group)
    header = list(cols)
    write_csv(folder / "trajectory.csv", header, zip(*(cols[c].tolist() for c in header)))
    return cols
