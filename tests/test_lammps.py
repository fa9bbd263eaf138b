"""The reader of LAMMPS (and LIGGGHTS) dump files: a dump written here from a known
motion reads back as that motion's depths, into trajectories; a malformed dump is
refused with its file and line."""

import warnings

import numpy as np
import pytest

import jaxpen

SURFACE = 0.09  # [m] the bed's free surface in the simulation's frame
D = 0.015  # [m]
DT = 1e-6  # [s] the simulation's timestep
CONDITIONS = dict(d=D, rho=7865.0, rho_g=2600.0, phi=0.554, h=0.01, omega=0.0)


def dump(path, steps, z_centre, columns="id type x y z vx vy vz", intruder=9, others=2, scaled=False):
    """A dump custom file: per snapshot the grains 1..others and the intruder."""
    zlo, zhi = -0.01, 0.2
    out = []
    for step, zc in zip(steps, z_centre):
        out += ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ATOMS", str(others + 1),
                "ITEM: BOX BOUNDS pp pp fm", "-0.07 0.07", "-0.07 0.07", f"{zlo} {zhi}", f"ITEM: ATOMS {columns}"]
        rows = [(k, 0.01 * k) for k in range(1, others + 1)] + [(intruder, zc)]
        for atom, z in rows:
            z = (z - zlo) / (zhi - zlo) if scaled else z
            out.append(f"{atom} 1 0.0 0.0 {float(z)!r} 0.0 0.0 -1.0")
    path.write_text("\n".join(out) + "\n")
    return path


def test_a_dump_reads_back_as_the_depths_of_the_motion_it_holds(tmp_path):
    steps = np.arange(0, 5000, 500)
    # the centre falls from 2 mm above contact to 6 mm below it, then rests
    depth = np.minimum(np.linspace(-0.002, 0.009, steps.size), 0.006)
    centre = SURFACE - depth + D / 2
    for scaled in (False, True):
        path = dump(tmp_path / f"drop_{scaled}.dump", steps, centre, scaled=scaled,
                    columns="id type x y zs vx vy vz" if scaled else "id type x y z vx vy vz")
        cols = jaxpen.read_lammps_dump(path, intruder=9, timestep=DT, surface=SURFACE, **CONDITIONS)
        keep = depth >= 0  # from the contact on
        np.testing.assert_allclose(cols["t"], steps[keep] * DT, rtol=1e-15)
        np.testing.assert_allclose(cols["z"], depth[keep], rtol=1e-12, atol=1e-15)
        assert set(cols["drop"]) == {f"drop_{scaled}"} and np.all(cols["d"] == D)
    traj = jaxpen.load_trajectories(cols)
    assert traj.n_drops == 1 and traj.z[-1] == pytest.approx(0.006) and traj.conditions["h"][0] == 0.01


@pytest.mark.parametrize("edit, message", [
    (lambda text: text.replace("ITEM: ATOMS id type x y z", "ITEM: ATOMS type x y z", 1),
     r"line 9: the ATOMS columns \['type', 'x', 'y', 'z', 'vx', 'vy', 'vz'\] lack 'id'"),
    (lambda text: text.replace("\n9 1 0.0 0.0", "\n7 1 0.0 0.0", 1),
     "line 12: the snapshot of timestep 0 has no atom of id 9"),
    (lambda text: text.replace("ITEM: TIMESTEP\n500", "ITEM: TIMESTEP\nfive", 1), "line 14: 'five' is not a timestep"),
    (lambda text: text.rsplit("\n", 2)[0] + "\n", "the file ends inside a snapshot"),
    (lambda text: "header\n" + text, r"line 1: 'header' where a snapshot should begin"),
])
def test_a_malformed_dump_is_refused_with_its_line(tmp_path, edit, message):
    path = dump(tmp_path / "drop.dump", [0, 500, 1000], [SURFACE + D / 2, SURFACE, SURFACE - 0.001])
    path.write_text(edit(path.read_text()))
    with pytest.raises(jaxpen.DataError, match=message) as e:
        jaxpen.read_lammps_dump(path, intruder=9, timestep=DT, surface=SURFACE, **CONDITIONS)
    assert str(path) in str(e.value)


def test_a_sphere_that_never_enters_or_rebounds_out_is_refused(tmp_path):
    above = dump(tmp_path / "above.dump", [0, 500], [SURFACE + 0.01, SURFACE + 0.009])
    with pytest.raises(jaxpen.DataError, match=r"never reaches the surface at 0.09 m"):
        jaxpen.read_lammps_dump(above, intruder=9, timestep=DT, surface=SURFACE, **CONDITIONS)
    out = dump(tmp_path / "out.dump", [0, 500, 1000], [SURFACE, SURFACE - 0.001, SURFACE + 0.02])
    with pytest.raises(jaxpen.DataError, match=r"line 36: .* above the surface at timestep 1000, after it entered"):
        jaxpen.read_lammps_dump(out, intruder=9, timestep=DT, surface=SURFACE, **CONDITIONS)


def test_final_depths_of_trajectories_are_their_last_frames_and_a_moving_drop_warns():
    cols = {"drop": ["a"] * 3 + ["b"] * 3, "d": [0.0254] * 6, "rho": [7800.0] * 6, "rho_g": [2500.0] * 6,
            "phi": [0.6] * 6, "h": [0.1] * 3 + [0.2] * 3, "omega": [0.0] * 3 + [30.0] * 3, "group": ["bed"] * 6,
            "t": [0.0, 0.001, 0.002, 0.01, 0.011, 0.012], "z": [0.0, 0.01, 0.01, 0.0, 0.02, 0.025],
            "sigma_z": [1e-4] * 6}
    traj = jaxpen.load_trajectories(cols)
    with pytest.warns(UserWarning, match=r"index 5: drop 'b' moves 0.005 m between its last two frames \(1 of 2"):
        ds = traj.depths()
    assert ds.n == 2 and ds.extra["drop"] == ["a", "b"] and list(ds.group) == ["bed", "bed"]
    np.testing.assert_array_equal(ds.columns["delta"], [0.01, 0.025])
    np.testing.assert_array_equal(ds.columns["sigma"], [1e-4, 1e-4])
    np.testing.assert_array_equal(ds.columns["h"], [0.1, 0.2])
    assert "may not have come to rest" in ds.warnings[-1]
    # the same frames interleaved (a drop's rows need not be adjacent), and a drop of one frame
    order = [0, 3, 1, 4, 2, 5]
    mixed = jaxpen.load_trajectories({k: [v[i] for i in order] for k, v in cols.items()})
    with pytest.warns(UserWarning, match="drop 'b' moves 0.005 m"):
        np.testing.assert_array_equal(mixed.depths().columns["delta"], [0.01, 0.025])
    one = jaxpen.load_trajectories({k: [v[2], v[5]] for k, v in cols.items()})  # each drop its last frame alone
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a single frame cannot be seen to move
        np.testing.assert_array_equal(one.depths().columns["delta"], [0.01, 0.025])


@pytest.mark.slow  # compiles a trajectory and a fit of its own size
def test_dem_dumps_of_the_models_own_motion_fit_back_to_its_parameters(tmp_path):
    """Dumps written from jaxpen.trajectory's motion (a stand-in for a DEM engine's,
    with its grains left out) of drops at rest by their last snapshot: read, joined,
    reduced to their final depths and fitted, they return the Kv, Kz0 and C that
    made them."""
    truth = dict(Kv=0.68, Kz0=26.84, C=0.03)
    runs = [(h, w) for h in (0.005, 0.02, 0.08, 0.3) for w in (0.0, 100.0, 200.0)]
    parts = []
    for k, (h, w) in enumerate(runs):
        cond = dict(CONDITIONS, h=h, omega=w)
        stop = float(jaxpen.trajectory(**cond, t=0.0, **truth).t_stop)
        t = np.linspace(0.0, 1.2 * stop, 60)
        z = np.asarray(jaxpen.trajectory(**cond, t=t, **truth).z)
        path = dump(tmp_path / f"run{k}.dump", np.round(t / DT).astype(int), SURFACE - z + D / 2, others=0)
        parts.append(jaxpen.read_lammps_dump(path, intruder=9, timestep=DT, surface=SURFACE, **cond))
    joined = {c: np.concatenate([p[c] for p in parts]) for c in parts[0]}
    res = jaxpen.fit(jaxpen.load_trajectories(joined).depths(), start={"Kv[all]": 0.5, "Kz0[all]": 20.0, "C": 0.01})
    for name, want in (("Kv[all]", truth["Kv"]), ("Kz0[all]", truth["Kz0"]), ("C", truth["C"])):
        assert res.value(name) == pytest.approx(want, rel=1e-6), name


# ---- Yade's text output (yade.plot.saveDataTxt) ------------------------------------

def yade_txt(path, t, z_centre, names=("t", "z", "vz")):
    """A saveDataTxt file: '# names' then tab-separated rows (gzip for .gz)."""
    import gzip

    rows = ["# " + "\t".join(names)] + ["\t".join([repr(float(a)), repr(float(b)), "-1.0"])
                                        for a, b in zip(t, z_centre)]
    text = "\n".join(rows) + "\n"
    if str(path).endswith(".gz"):
        with gzip.open(path, "wt") as f:
            f.write(text)
    else:
        path.write_text(text)
    return path


def test_a_yade_text_file_reads_back_as_the_depths_of_the_motion_it_holds(tmp_path):
    t = 0.3 + np.arange(12) * 1e-4  # O.time: the contact need not be at t = 0
    depth = np.minimum(np.linspace(-0.002, 0.009, t.size), 0.006)
    for name in ("run7.txt", "run7.txt.gz"):
        cols = jaxpen.read_yade_txt(yade_txt(tmp_path / name, t, SURFACE - depth + D / 2), surface=SURFACE,
                                    **CONDITIONS)
        keep = depth >= 0
        np.testing.assert_array_equal(cols["t"], t[keep])
        np.testing.assert_allclose(cols["z"], depth[keep], rtol=1e-12, atol=1e-15)
        assert set(cols["drop"]) == {"run7"} and np.all(cols["rho_g"] == 2600.0)
    traj = jaxpen.load_trajectories(cols)
    assert traj.n_drops == 1 and traj.z[-1] == pytest.approx(0.006)
    # the user's own column names
    named = yade_txt(tmp_path / "named.txt", t, SURFACE - depth + D / 2, names=("time", "zc", "vz"))
    cols = jaxpen.read_yade_txt(named, surface=SURFACE, t="time", z="zc", group="bed", **CONDITIONS)
    np.testing.assert_allclose(cols["z"], depth[depth >= 0], rtol=1e-12, atol=1e-15)
    assert set(cols["group"]) == {"bed"}


@pytest.mark.parametrize("edit, message", [
    (lambda text: text.replace("# t\tz\tvz", "t z vz", 1), r"line 1: 't z vz' does not name the columns"),
    (lambda text: text.replace("# t\tz\tvz", "# time\tz\tvz", 1), r"line 1: no column 't' among \['time', 'z', 'vz'\]"),
    (lambda text: text.replace("\t-1.0\n", "\n", 1), "line 2: 2 values for the 3 columns of line 1"),
    (lambda text: text.replace("0.0915", "nan", 1), "line 3, column 'z': 'nan' is not a finite number"),
    (lambda text: text.replace("0.0002\t", "0.0001\t", 1), r"line 4, column 't': t = 0.0001 s does not follow "
                                                            r"0.0001 s on line 3"),
])
def test_a_malformed_yade_file_is_refused_with_its_line(tmp_path, edit, message):
    path = yade_txt(tmp_path / "drop.txt", [0.0, 1e-4, 2e-4], [SURFACE + D / 2, 0.0915, SURFACE - 0.001])
    path.write_text(edit(path.read_text()))
    with pytest.raises(jaxpen.DataError, match=message):
        jaxpen.read_yade_txt(path, surface=SURFACE, **CONDITIONS)
