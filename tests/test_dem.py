"""jaxpen.dem against what a DEM run must give: the initial conditions asked for
(units), a run that reproduces itself from its seed and from its own deck, a deeper
stop for a faster impact, and a trajectory that jaxpen reads. The DEM itself has
no closed form: the study in fits/dem_sweep.py compares it with the model."""

import filecmp
import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import jaxpen
import jaxpen.dem as dem

GRAINS = dem.Grains(d=2.5e-3)
BED = dict(grains=GRAINS, container_d=0.03, depth=0.02, settle_time=0.3)
SPHERE = dict(d=8e-3, rho=7800.0)
GRAINS_SWEEP_D = 3e-3  # the sweep's grain diameter [m] (fits/dem_sweep.py)


@pytest.fixture(scope="module")
def bed(tmp_path_factory):
    return dem.make_bed(tmp_path_factory.mktemp("dem") / "bed", seed=3, **BED)


def _frames(path):
    """(step, z, vz, omegaz) rows of a drop.dump."""
    blocks = path.read_text().split("ITEM: TIMESTEP\n")[1:]
    return np.array([[float(b.split("\n")[0]), *map(float, b.split("\n")[8].split()[1:])] for b in blocks])


@pytest.mark.slow  # LAMMPS runs of seconds each
def test_a_bed_is_its_seed_and_a_drop_starts_as_asked(bed, tmp_path):
    # the same seed, the same bed (byte for byte); the saved bed loads back
    again = dem.make_bed(tmp_path / "again", seed=3, **BED)
    assert filecmp.cmp(bed.folder / "bed.data", again.folder / "bed.data", shallow=False)
    assert dem.Bed.load(bed.folder) == bed
    n_expected = round(0.6 * math.pi * 0.015 ** 2 * 0.02 / (math.pi / 6 * 2.5e-3 ** 3 * 1.01))
    assert bed.n_grains == n_expected
    # settled grains: a random close packing of frictional spheres lies between
    # random loose packing (0.55) and random close packing (0.64)
    assert 0.55 < bed.phi < 0.645, bed.phi
    assert 0.5 * 0.02 < bed.surface < 1.5 * 0.02, bed.surface
    # the first frame holds what was asked, in SI: the contact, sqrt(2 g h), omega
    h, omega = 0.1, 40.0
    cols = dem.drop(bed, tmp_path / "fast", h=h, omega=omega, **SPHERE)
    step, z, vz, wz = _frames(tmp_path / "fast" / "drop.dump")[0]
    # it starts at the surface, or touching (not overlapping) a grain that stands higher under it,
    # at the speed of a fall from h above the surface
    a = np.loadtxt(bed.folder / "grains.dump", skiprows=9)
    gap = np.hypot(np.hypot(a[:, 2], a[:, 3]), a[:, 4] - z) - (a[:, 1] + 0.5 * SPHERE["d"])
    above = z - (bed.surface + 0.5 * SPHERE["d"])
    assert step == 0 and above >= 0 and gap.min() >= -1e-12 * SPHERE["d"]
    assert above == 0 or gap.min() <= 1e-12 * SPHERE["d"], (above, gap.min())
    assert vz == pytest.approx(-math.sqrt(2 * 9.81 * (h - above)), rel=1e-11) and wz == omega
    assert cols["z"][0] >= 0 and cols["t"][0] <= above / abs(vz) + 2e-4  # the first frame at the surface
    # the deck beside the output reruns by hand to the same frames
    rerun = tmp_path / "rerun"
    shutil.copytree(tmp_path / "fast", rerun)
    (rerun / "drop.dump").unlink()
    exe, env = dem.lmp_command()
    shutil.copy(bed.folder / "bed.data", tmp_path / "bed.data")  # the deck reads the bed by its relative path
    deck = (rerun / "drop.in").read_text()
    rel = os.path.relpath(bed.folder / "bed.data", tmp_path / "fast")
    (rerun / "drop.in").write_text(deck.replace(f"read_data {rel}", f"read_data {bed.folder / 'bed.data'}"))
    subprocess.run([exe, "-in", "drop.in", "-screen", "none", "-log", "none"], cwd=rerun, env=env, check=True)
    assert filecmp.cmp(rerun / "drop.dump", tmp_path / "fast" / "drop.dump", shallow=False)
    # it stopped: its last 2 ms moved less than 0.1 % of d, within the run's limit
    t, depth = cols["t"], cols["z"]
    last = t > t[-1] - 2e-3
    assert np.ptp(depth[last]) < 1e-3 * SPHERE["d"] and t[-1] < 0.3
    # a slower impact stops shallower (the sphere's depth grows with h in every DEM and experiment)
    slow = dem.drop(bed, tmp_path / "slow", h=0.01, omega=0.0, **SPHERE)
    assert 0 < slow["z"][-1] < 0.8 * depth[-1], (slow["z"][-1], depth[-1])
    # the trajectories load as a user's would, and give their depths to a fit
    traj = jaxpen.load_trajectories(tmp_path / "fast" / "trajectory.csv")
    assert traj.drops == ("fast",) and traj.conditions["phi"][0] == bed.phi
    ds = traj.depths()
    assert ds.columns["delta"][0] == depth[-1] and ds.columns["h"][0] == h


def test_bad_sizes_are_refused_before_lammps_runs(tmp_path):
    with pytest.raises(ValueError, match=r"container_d = 0.005 m is narrower than four grains"):
        dem.make_bed(tmp_path, container_d=0.005)
    with pytest.raises(ValueError, match=r"Grains.restitution must be in \(0, 1\], got 1.5"):
        dem.Grains(restitution=1.5)
    assert not any(tmp_path.iterdir())


def test_the_surface_of_a_lattice_and_the_packing_of_a_uniform_cloud():
    from jaxpen._dem.lammps import _surface_and_phi

    # the top of a simple cubic lattice of spheres (diameter a = its spacing): the
    # top layer's centres plus a/2
    a, radius, layers = 1e-3, 30e-3, 60
    g = np.arange(-40, 41) * a
    x, y, z = (u.ravel() for u in np.meshgrid(g, g, (np.arange(layers) + 0.5) * a, indexing="ij"))
    inside = np.hypot(x, y) < radius
    surface, _ = _surface_and_phi(np.full(inside.sum(), a / 2), x[inside], y[inside], z[inside], radius, a)
    assert surface == pytest.approx(layers * a, rel=1e-12)
    # centres uniform in a cylinder: the count in the measured region is binomial,
    # so the packing it gives is M v / V (the cloud's) within 4 of its standard deviations
    rng = np.random.default_rng(0)
    m, r, height = 200_000, 0.4e-3, 60e-3
    rho, theta = radius * np.sqrt(rng.uniform(size=m)), rng.uniform(0, 2 * np.pi, m)
    x, y, z = rho * np.cos(theta), rho * np.sin(theta), rng.uniform(0, height, m)
    z[0] = height  # the top grain, so that the top layer lies at the cloud's top
    surface, phi = _surface_and_phi(np.full(m, r), x, y, z, radius, 2 * r)
    truth = m * 4 / 3 * math.pi * r ** 3 / (math.pi * radius ** 2 * height)
    p_in = (radius - 4 * r) ** 2 / radius ** 2 * (surface - 8 * r) / height  # the region: 2 d = 4 r from each side
    assert abs(phi - truth) <= 4 * truth * math.sqrt((1 - p_in) / (m * p_in)), (phi, truth)


def test_the_shipped_sweep_is_its_decks():
    """data/dem_sweep: each drop's deck starts the sphere at its bed's surface (or a
    height s above it, touching a grain) at the speed of a fall from h above the
    surface, with its spin; its frames begin there; every deck reads its bed's
    grains where they are remade."""
    import re

    root = Path(__file__).resolve().parent.parent / "data" / "dem_sweep"
    traj = jaxpen.load_trajectories(root / "trajectories.csv")
    assert traj.n_drops == 60 and sorted(set(traj.group)) == ["dense", "loose"]
    beds = {b: dem.Bed.load(root / b / "bed") for b in ("loose", "dense")}
    for i, name in enumerate(traj.drops):
        bed, (d, h, omega, g) = traj.group[i], (traj.conditions[q][i] for q in ("d", "h", "omega", "g"))
        deck = (root / bed / "drops" / name / "drop.in").read_text()
        s = float(re.search(r"create_atoms 2 single 0 0 (\S+) units box", deck)[1]) - beds[bed].surface - d / 2
        v = math.sqrt(2 * g * (h - s))
        assert 0 <= s < GRAINS_SWEEP_D and f"velocity sphere set 0 0 {-v:.17g} units box" in deck, (name, s)
        assert f"set group sphere omega 0 0 {omega:.17g}" in deck, name
        assert "read_data ../../bed/bed.data" in deck and (root / bed / "bed" / "bed.in").exists()
        first = traj.frames(i)[0]
        assert 0 <= traj.z[first] and traj.t[first] <= s / v + 2e-4, name  # the first frame at the surface
        assert traj.conditions["phi"][i] == beds[bed].phi
