"""Trajectory data: `load_trajectories` from a long CSV file and from columns,
its refusals (file, line and column named, the value read shown) and its unit
warnings.

No solver runs here: the loader is numpy only.
"""

import warnings

import numpy as np
import pytest

from jaxpen import DataError, Trajectories, load_trajectories
from jaxpen._data.drops import UnitWarning

HEADER = "drop,d,rho,rho_g,phi,h,omega,t,z"
STEEL = "0.0254,7800,2500,0.6,0.1,0"  # d, rho, rho_g, phi, h, omega of drop a
GLASS = "0.02,2500,2500,0.58,0.2,31.4"  # those of drop b


def write(tmp_path, header, rows, name="traj.csv"):
    p = tmp_path / name
    p.write_text("\n".join([header, *rows]) + "\n")
    return p


def frames(cond, drop, times_depths):
    return [f"{drop},{cond},{t},{z}" for t, z in times_depths]


A = frames(STEEL, "a", [(-0.001, 0), (0.0, 0.0005), (0.001, 0.0021), (0.002, 0.0030)])
B = frames(GLASS, "b", [(0.010, 0.001), (0.011, 0.004)])


def refused(source, **kw):
    with pytest.raises(DataError) as e:
        load_trajectories(source, **kw)
    return str(e.value)


def test_round_trip_of_a_written_file(tmp_path):
    # rows of the two drops interleaved: a drop's frames need not be adjacent
    rows = [A[0], B[0], A[1], A[2], B[1], A[3]]
    sigma = ["0.0001", "0.0002", "0.0001", "0.0001", "0.0002", "0.0001"]
    p = write(tmp_path, HEADER + ",sigma_z,group,note", [f"{r},{s},{g},x" for r, s, g in
                                                          zip(rows, sigma, "ABAABA", strict=True)])
    tr = load_trajectories(p)
    assert isinstance(tr, Trajectories) and tr.path == str(p) and tr.row_kind == "line"
    assert tr.drops == ("a", "b") and tr.n_drops == 2 and tr.n_frames == 6
    np.testing.assert_array_equal(tr.drop, [0, 1, 0, 0, 1, 0])
    np.testing.assert_array_equal(tr.lines, [2, 3, 4, 5, 6, 7])
    np.testing.assert_array_equal(tr.t, [-0.001, 0.010, 0.0, 0.001, 0.011, 0.002])
    np.testing.assert_array_equal(tr.z, [0.0, 0.001, 0.0005, 0.0021, 0.004, 0.0030])
    np.testing.assert_array_equal(tr.sigma_z, [1e-4, 2e-4, 1e-4, 1e-4, 2e-4, 1e-4])
    expect = {"d": [0.0254, 0.02], "rho": [7800, 2500], "rho_g": [2500, 2500], "phi": [0.6, 0.58],
              "h": [0.1, 0.2], "omega": [0, 31.4], "g": [9.81, 9.81]}
    assert sorted(tr.conditions) == sorted(expect)
    for c, v in expect.items():
        np.testing.assert_array_equal(tr.conditions[c], v, err_msg=c)
        assert tr.conditions[c].dtype == np.float64
    assert list(tr.group) == ["A", "B"] and tr.warnings == ()
    np.testing.assert_array_equal(tr.frames(0), [0, 2, 3, 5])
    np.testing.assert_array_equal(tr.frames(1), [1, 4])
    with pytest.raises(ValueError):
        tr.z[0] = 1.0  # read-only


def test_defaults_without_optional_columns_and_numeric_ids(tmp_path):
    p = write(tmp_path, HEADER + ",g", [r.replace("a,", "7,", 1) + ",9.8" for r in A])
    tr = load_trajectories(p)
    assert tr.drops == ("7",) and tr.sigma_z is None and list(tr.group) == ["all"]
    np.testing.assert_array_equal(tr.conditions["g"], [9.8])


def test_mapping_of_columns_equals_the_file(tmp_path):
    tr_file = load_trajectories(write(tmp_path, HEADER, A + B))
    rows = [r.split(",") for r in A + B]
    names = HEADER.split(",")
    lists = {c: [r[k] if c == "drop" else float(r[k]) for r in rows] for k, c in enumerate(names)}
    arrays = {c: (np.array(v) if c != "drop" else v) for c, v in lists.items()}

    class Frame:  # what load_trajectories uses of a pandas DataFrame: keys() and [name]
        def keys(self):
            return iter(names)

        def __getitem__(self, c):
            return arrays[c]

    for source in (lists, arrays, Frame()):
        tr = load_trajectories(source, name="camera")
        assert tr.path == "camera" and tr.row_kind == "index" and tr.drops == ("a", "b")
        np.testing.assert_array_equal(tr.lines, np.arange(6))
        for f in ("drop", "t", "z"):
            np.testing.assert_array_equal(getattr(tr, f), getattr(tr_file, f))
        for c in tr_file.conditions:
            np.testing.assert_array_equal(tr.conditions[c], tr_file.conditions[c])


def test_mapping_refusals_name_index_and_column():
    cols = {c: [float(x)] * 2 for c, x in zip(("d", "rho", "rho_g", "phi", "h", "omega"), STEEL.split(","),
                                              strict=True)}
    cols.update(drop=["a", "a"], t=[0.0, 0.001], z=[0.0, 0.002])
    assert load_trajectories(cols).n_frames == 2
    assert refused({**cols, "t": [0.001, 0.0]}, name="cam") == (
        "cam, index 1, column 't': 0.0 is not after 0.001 on index 0, the frame of drop 'a' before it: "
        "times must increase within a drop")
    assert refused({**cols, "z": [0.0, "x"]}) == "<columns>, index 1, column 'z': 'x' is not a number"
    assert refused({**cols, "drop": ["a", 1.5]}) == (
        "<columns>, index 1, column 'drop': 1.5 (float) is not a drop id (text or a whole number)")
    assert refused({**cols, "z": [0.0]}).startswith("<columns>, index 1, column 'z': 1 values")
    assert "missing required column(s) 'drop'" in refused({c: v for c, v in cols.items() if c != "drop"})
    with pytest.raises(TypeError, match="load_trajectories: expected a mapping"):
        load_trajectories([1, 2, 3])


@pytest.mark.parametrize("rows, expect", [
    ([A[0], A[1].replace(STEEL, STEEL.replace("0.1,0", "0.2,0"))],
     "line 3, column 'h': 0.2, but 0.1 on line 2, the first frame of drop 'a': a drop's conditions are the "
     "same on each of its rows"),
    ([A[0], B[0], A[1].replace("0.0254", "0.025")],
     "line 4, column 'd': 0.025, but 0.0254 on line 2, the first frame of drop 'a'"),
    ([A[0], A[2], A[1]],
     "line 4, column 't': 0.0 is not after 0.001 on line 3, the frame of drop 'a' before it: times must "
     "increase within a drop"),
    ([A[0], A[1], A[1]], "line 4, column 't': 0.0 is not after 0.0 on line 3"),
    ([A[0], A[1][:-len("0.0005")] + "-0.0005"],
     "line 3, column 'z': -0.0005 is < 0: z must be >= 0 m, positive downward (the depth below the free surface)"),
    (frames(STEEL, "a", [(0.0, 0.0005), (0.001, 0.0021), (0.002, 0.0001)]),
     "line 4, column 'z': 0.0001, the last frame of drop 'a', is above 0.0005 on line 2, its first: the sphere "
     "rises"),
    ([A[0]], "line 2, column 'z': 0, the last frame of drop 'a', is not > 0: the sphere never enters the bed"),
    ([A[0], A[1] + ",1"], "line 3: 10 fields, the header has 9"),
    ([A[0], A[1].rsplit(",", 1)[0]], "line 3: 8 fields, the header has 9"),
    ([A[0], A[1].replace("0.0005", "half")], "line 3, column 'z': 'half' is not a number"),
    ([A[0], A[1].replace(",0.0,", ",,")], "line 3, column 't': empty value"),
    ([A[0], A[1].replace("7800", "-7800")], "line 3, column 'rho': -7800 is not > 0"),
    ([A[0], "," + A[1].split(",", 1)[1]], "line 3, column 'drop': empty drop id"),
])
def test_file_refusals_name_file_line_and_column(tmp_path, rows, expect):
    p = write(tmp_path, HEADER, rows)
    msg = refused(p)
    assert msg.startswith(f"{p}, ") and expect in msg, msg


def test_the_first_rising_drop_is_the_one_refused(tmp_path):
    # 0.0001 < 0.0005 only in drop a; drop b's frames, read in file order, descend
    rows = [A[1], B[0], B[1], *frames(STEEL, "a", [(0.002, 0.0001)])]
    assert "line 5, column 'z': 0.0001, the last frame of drop 'a'" in refused(write(tmp_path, HEADER, rows))


def test_group_and_g_are_conditions_of_a_drop(tmp_path):
    p = write(tmp_path, HEADER + ",group,g", [A[0] + ",x,9.81", A[1] + ",y,9.81"])
    assert f"{p}, line 3, column 'group': y, but x on line 2, the first frame of drop 'a'" in refused(p)
    p = write(tmp_path, HEADER + ",g", [A[0] + ",9.81", A[1] + ",9.8"], name="g.csv")
    assert f"{p}, line 3, column 'g': 9.8, but 9.81 on line 2" in refused(p)


@pytest.mark.parametrize("header, rows, expect", [
    (HEADER.replace(",z", ""), [A[0].rsplit(",", 1)[0]],
     ", line 1: missing required column(s) 'z' (required: drop, d, rho, rho_g, phi, h, omega, t, z)"),
    (HEADER.replace("drop,", "id,"), A[:1], ", line 1: missing required column(s) 'drop'"),
    (HEADER, [], ": header but no data rows"),
    ("", [], ", line 1: empty header row"),
    (HEADER.replace(",z", ",t"), A[:1], ", line 1, column 't': duplicate column name"),
])
def test_header_refusals(tmp_path, header, rows, expect):
    p = write(tmp_path, header, rows)
    msg = refused(p)
    assert msg.startswith(f"{p}{expect}"), msg


def test_empty_and_missing_files(tmp_path):
    p = tmp_path / "empty.csv"
    p.write_text("")
    assert refused(p) == f"{p}: empty file (no header row)"
    assert refused(tmp_path / "none.csv").startswith(f"{tmp_path / 'none.csv'}: cannot read file")


def test_unit_warnings_are_warned_and_kept(tmp_path):
    mm = frames(STEEL, "a", [(0.0, 0.0), (0.001, 2.1), (0.002, 3.0)])  # z in mm
    g_cm3 = frames(STEEL.replace("7800", "7.8"), "b", [(0.0, 0.001), (0.001, 0.003)])  # rho in g/cm^3
    p = write(tmp_path, HEADER, mm + frames(STEEL, "c", [(0.0, 0.0), (0.001, 0.002)]) + g_cm3)
    with pytest.warns(UnitWarning) as rec:
        tr = load_trajectories(p)
    msgs = [str(w.message) for w in rec if issubclass(w.category, UnitWarning)]
    assert sorted(msgs) == sorted(tr.warnings) and len(msgs) == 2
    rho = next(m for m in msgs if "'rho'" in m)
    z = next(m for m in msgs if "'z'" in m)
    assert rho.startswith(f"{p}, line 7, column 'rho': 7.8 (1 of 3 drops below 50 kg/m^3")
    assert "these drops alone are plausible in g/cm^3: check the units of rho (expected in kg/m^3)" in rho
    assert z.startswith(f"{p}, line 4, column 'z': 3.0 (the last z of drop 'a', read as its depth delta) "
                        "(1 of 3 drops above 1 m")
    np.testing.assert_array_equal(tr.z[:3], [0.0, 2.1, 3.0])  # warned, not changed


def test_plausible_data_warn_nothing(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_trajectories(write(tmp_path, HEADER, A + B)).warnings == ()
