"""Plausibility warnings: values valid as numbers but outside the plausible SI
ranges (jaxpen._data.plausible.PLAUSIBLE) warn naming the column, the rows and the unit that
fixes the whole column; the warnings stay on the Dataset, in fit.json and in the
FitResult of a fit.

Built from the shipped example with one column rescaled, as a unit slip would give.
"""

import functools
import math
import warnings

import numpy as np
import pytest

import jaxpen
from jaxpen._data.csvfile import load_csv
from jaxpen._data.drops import Dataset, UnitWarning
from jaxpen._data.plausible import PLAUSIBLE, _rpm_like, round_in_rpm

RPM = 60 / (2 * math.pi)  # rad/s -> rpm


@functools.cache
def example():
    return jaxpen.load_example()


def example_columns(**scale):
    """The example's columns, each of `scale` multiplied by its factor."""
    ds = example()
    cols = {k: np.array(v) for k, v in ds.columns.items() if v is not None}
    cols["group"] = ds.group
    cols["source"] = ds.extra["source"]
    for k, f in scale.items():
        cols[k] = cols[k] * f
    return cols


def caught(fn, *args, **kw):
    """(the result of fn, the UnitWarning messages it gave)."""
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        out = fn(*args, **kw)
    return out, [str(w.message) for w in rec if issubclass(w.category, UnitWarning)]


@pytest.mark.parametrize("column", ["d", "rho", "rho_g", "h", "omega", "delta"])
def test_the_largest_float_in_a_column_gives_its_unit_warning_and_nothing_else(column):
    # a value that overflows in another unit (1.8e308 kg/m^3 in g/cm^3) is implausible, not a numpy warning
    cols = example_columns()
    cols[column] = cols[column].copy()
    cols[column][0] = np.finfo(float).max
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        Dataset.from_columns(cols)
    assert [w.category for w in rec] == [UnitWarning], [str(w.message) for w in rec]
    assert f"column '{column}'" in str(rec[0].message) or "swapped" in str(rec[0].message)


def test_a_subnormal_spin_is_not_taken_for_rpm():
    # its rad/s value underflows: it has no significant digits to be round in
    assert round_in_rpm(5e-324) == (False, 1.0)
    cols = example_columns()
    cols["omega"] = np.where(cols["omega"] == cols["omega"].max(), 5e-324, cols["omega"])
    ds, msgs = caught(Dataset.from_columns, cols)
    assert ds.n == len(cols["omega"]) and msgs == []


# (rescaling, the column named, rows outside, what is outside, the unit(s) that fix the column)
SLIPS = {
    "d in mm": (dict(d=1e3), "d", 92, "above 0.5 m", "plausible in mm: give d in m"),
    "delta in mm": (dict(delta=1e3), "delta", 92, "above 1 m or with delta / d above 20",
                    "plausible in mm: give delta in m"),
    "h in cm": (dict(h=1e2), "h", 34, "above 10 m", "plausible in cm or mm: give h in m"),
    "omega in rpm": (dict(omega=RPM), "omega", 8, "with nu = |omega| d / sqrt(2 g h) above 30",
                     "plausible in rpm: give omega in rad/s (rad/s = rpm x 2 pi / 60)"),
    "rho in g/cm^3": (dict(rho=1e-3), "rho", 92, "below 50 kg/m^3",
                      "plausible in g/cm^3: give rho in kg/m^3 (kg/m^3 = g/cm^3 x 1000)"),
    "sigma in mm, delta in m": (dict(sigma=1e3), "sigma", 92, "with sigma / delta above 1",
                                "plausible in cm or mm: give sigma in m"),
}


def test_the_example_and_its_ranges_raise_nothing():
    ds, msgs = caught(jaxpen.load_example)
    assert msgs == [] and ds.warnings == ()
    c = ds.columns
    for p in PLAUSIBLE.values():  # with room to spare: each quantity well inside its range
        q = p.of(c)
        if p.name == "phi":  # a fraction between packings: between random loose and close packing
            assert np.all(q >= 0.55) and np.all(q <= 0.64), q
        else:
            assert np.all(q >= 2 * p.lo) and np.all(q <= p.hi / 1.5), p.name


@pytest.mark.parametrize("slip", list(SLIPS))
def test_a_unit_slip_warns_naming_column_rows_and_unit(slip):
    scale, col, k, outside, unit = SLIPS[slip]
    ds, msgs = caught(Dataset.from_columns, example_columns(**scale), name="slip")
    assert len(msgs) == 1, msgs  # one slip, one warning: derived quantities of that column are not repeated
    (msg,) = msgs
    assert msg.startswith("slip, index ") and f"column '{col}': " in msg, msg
    assert f"({k} of 92 rows {outside}; plausible: " in msg and f"the whole column is {unit}" in msg, msg
    assert ds.warnings == (msg,)
    first = int(msg.split("index ")[1].split(",")[0])  # the first row outside
    assert first == min(i for i in range(ds.n) if not _plausible_row(ds, col, i))
    # kept through fit.json's layout, and by a subset
    assert Dataset.from_dict(ds.to_dict()).warnings == ds.warnings
    assert ds.subset(np.arange(3)).warnings == ds.warnings


def _plausible_row(ds, col, i):
    c = {k: None if v is None else v[i:i + 1] for k, v in ds.columns.items()}
    return all(bool(np.all((p.of(c) >= p.lo) & (p.of(c) <= p.hi))) for p in PLAUSIBLE.values() if p.column == col)


def test_a_file_names_its_path_and_line(tmp_path):
    cols = example_columns(h=1e2)
    names = list(cols)
    path = tmp_path / "cm.csv"
    path.write_text(",".join(names) + "\n" + "".join(",".join(str(cols[k][i]) for k in names) + "\n"
                                                     for i in range(len(cols["d"]))))
    ds, (msg,) = caught(load_csv, path)
    first = int(np.flatnonzero(cols["h"] > 10)[0])
    assert msg.startswith(f"{path}, line {first + 2}, column 'h': {cols['h'][first]} (34 of 92 rows above 10 m")
    assert ds.warnings == (msg,)


def test_two_slips_warn_once_each():
    _, msgs = caught(Dataset.from_columns, example_columns(d=1e3, delta=1e3))
    assert [m.split("column ")[1].split(":")[0] for m in msgs] == ["'d'", "'delta'"]
    assert "delta / d" not in msgs[1]  # the ratio of two slipped columns is not judged


def test_no_unit_that_fixes_it_is_said():
    _, (msg,) = caught(Dataset.from_columns, example_columns(d=1e-3))
    assert "(92 of 92 rows below 0.2 mm; plausible: d from 0.2 mm to 0.5 m)" in msg
    assert "no unit (cm, mm) makes them plausible: check these values (d in m)" in msg


def test_a_column_in_two_units_is_judged_whole():
    cols = example_columns()
    cols["d"] = np.where(np.arange(92) < 50, cols["d"], cols["d"] * 1e3)  # the later rows in mm
    _, (msg,) = caught(Dataset.from_columns, cols)
    assert "index 50, column 'd': 20.0 (42 of 92 rows above 0.5 m" in msg, msg
    assert ("no one unit makes the whole column plausible, but these rows alone are plausible in mm: check the "
            "units of d (expected in m)") in msg, msg
    # a column whose plausible range starts at 0 is plausible whole in the smaller unit
    cols = example_columns()
    cols["h"] = np.where(np.arange(92) < 50, cols["h"], cols["h"] * 1e3)
    _, (msg,) = caught(Dataset.from_columns, cols)
    assert "the whole column is plausible in cm or mm: give h in m" in msg, msg


def test_values_too_small_and_too_large_are_both_counted():
    cols = example_columns()
    cols["delta"] = cols["delta"].copy()
    cols["delta"][[3, 5]] = [2.0, 5e-6]
    _, (msg,) = caught(Dataset.from_columns, cols)
    assert "index 3, column 'delta': 2.0 (2 of 92 rows outside 10 um to 1 m" in msg, msg


def test_swapped_columns_warn_once_naming_both():
    cols = example_columns()
    cols["phi"], cols["delta"] = cols["delta"], cols["phi"]
    _, (msg,) = caught(Dataset.from_columns, cols, name="swap")
    assert msg.startswith("swap, index 0, column 'phi': ") and "(92 of 92 rows below 0.3; plausible: phi from 0.3 " \
        "to 0.74)" in msg, msg
    assert "columns 'phi' and 'delta' look swapped: exchanged, every value of both is plausible" in msg, msg
    # one column alone far off, with no column to exchange it with: no swap is claimed
    _, (msg,) = caught(Dataset.from_columns, example_columns(phi=1 / 6), name="low")  # 0.1 and 0.092
    assert "column 'phi'" in msg and msg.endswith("plausible: phi from 0.3 to 0.74); check these values"), msg


def test_a_depth_of_many_diameters_warns():
    # twice the published top of ~10 d; the example's deepest drop is 5 d
    cols = example_columns()
    cols["delta"] = np.where(np.arange(92) == 7, 25 * cols["d"], cols["delta"])
    _, (msg,) = caught(Dataset.from_columns, cols)
    assert "index 7, column 'delta'" in msg and "(1 of 92 rows with delta / d above 20" in msg, msg


def rpm_columns(rad_s, written=repr):
    """The example's experiments with nu < 3 (rpm leaves their nu below 30 and the
    rim speed below 30 m/s: the ranges of PLAUSIBLE do not see it), the spins rad_s
    [rad/s] there written in rpm as `written` writes a float."""
    cols = example_columns()
    nu = np.abs(cols["omega"]) * cols["d"] / np.sqrt(2 * cols["g"] * cols["h"])
    keep = (nu < 3) & (cols["group"] == "experiment")
    cols = {k: np.asarray(v)[keep] for k, v in cols.items()}
    cols["omega"] = np.array([float(written(float(w) * RPM)) for w in np.asarray(rad_s)[keep]])
    return cols


@pytest.mark.parametrize("written, chance", [(repr, "5e-62"), (lambda x: f"{x:.4f}", "1e-15")])
def test_round_rad_s_spins_written_in_rpm_warn(written, chance):
    cols = rpm_columns(example_columns()["omega"], written)
    ds, (msg,) = caught(Dataset.from_columns, cols, name="rpm")
    spins = cols["omega"] != 0
    assert msg.startswith(f"rpm, index {np.argmax(spins)}, column 'omega': {float(cols['omega'][spins][0])!r} "
                          f"({spins.sum()} of {ds.n} rows spin; every spin is a round number of rad/s written in rpm: "
                          "2, 4, 6, 8, 10 rad/s x 60 / (2 pi), a pattern spins measured in rad/s show with "
                          f"probability {chance}); "), msg
    assert msg.endswith("the column reads as rpm: give omega in rad/s (rad/s = rpm x 2 pi / 60)"), msg
    assert ds.warnings == (msg,)


def test_spins_that_are_round_as_written_are_judged_as_rad_s():
    omega = example_columns()["omega"]
    assert caught(Dataset.from_columns, rpm_columns(omega / RPM))[1] == []  # the spins in rad/s: 2, 4, ... 10
    # to 3 digits (19.1) or 2 decimals (19.10 reads as 19.1) every spin is round as written: read as rad/s
    for written in (lambda x: f"{x:.3g}", lambda x: f"{x:.2f}"):
        assert caught(Dataset.from_columns, rpm_columns(omega, written))[1] == []


def test_spins_measured_in_rad_s_do_not_look_like_rpm():
    # 400 data sets of five spins measured to 4 significant digits (1.000 to 99.99
    # rad/s): the chance of a false alarm is below FALSE_ALARM = 1e-3 each
    rng = np.random.default_rng(7)
    for _ in range(400):
        spins = np.array([float(f"{w:.3e}") for w in 10 ** rng.uniform(0, 2, 5)])
        assert _rpm_like(np.concatenate([[0.0], spins])) is None, spins


@pytest.mark.parametrize("digits", [4, 5, 6])
def test_the_chance_of_a_round_spin_in_rpm_is_its_rate(digits):
    # spins with `digits` significant digits, log-uniform over 1 to 1000 rad/s: the
    # fraction matching round_in_rpm is its chance, to 4 binomial sigmas
    rng = np.random.default_rng(digits)
    xs = [float(f"{x:.{digits - 1}e}") for x in 10 ** rng.uniform(0, 3, 30000)]
    xs = [x for x in xs if len(np.format_float_scientific(x, unique=True, trim="-").split("e")[0]) - 1 == digits]
    match, chance = np.array([round_in_rpm(x) for x in xs]).T
    p = chance.mean()
    assert abs(match.mean() - p) < 4 * np.sqrt(p * (1 - p) / len(xs)) + 3e-4, (match.mean(), p)


def test_a_sphere_laid_on_the_bed_has_no_spin_ratio_to_judge():
    cols = {k: v[:3] for k, v in example_columns().items()}
    cols["h"] = np.array([0.0, 0.1, 0.1])  # omega = 0 there
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert Dataset.from_columns(cols).warnings == ()


def test_dataset_from_an_older_fit_json_has_no_warnings():
    d = example().to_dict()
    del d["warnings"]
    assert Dataset.from_dict(d).warnings == ()


# ---- the fit carries them -------------------------------------------------------

# the slips whose poor fits take longest (5 to 20 s) are in the slow tier; the others
# carry the same message through the same code
SLOW_FITS = {"d in mm", "delta in mm", "rho in g/cm^3", "h in cm"}


@pytest.mark.parametrize("slip", [pytest.param(s, marks=pytest.mark.slow) if s in SLOW_FITS else s for s in SLIPS])
def test_the_fit_keeps_the_datas_warnings(slip, tmp_path):
    ds, (msg,) = caught(Dataset.from_columns, example_columns(**SLIPS[slip][0]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the fit's own (a poor fit of slipped data) are not the point here
        res = jaxpen.fit(ds, fix=jaxpen.EXAMPLE_FIXED, search="ode")
    assert res.warnings[0] == msg
    assert f"  - {msg}" in str(res)  # the report's Warnings section
    res.to_json(tmp_path / "fit.json")
    back = jaxpen.FitResult.from_json(tmp_path / "fit.json")
    assert back.warnings[0] == msg and back.data.warnings == (msg,)


def test_fitting_columns_and_the_stepwise_fit_keep_them_too():
    res, (msg,) = caught(jaxpen.fit, example_columns(h=1e2), fix=jaxpen.EXAMPLE_FIXED, search="ode")
    assert res.warnings[0] == msg and "column 'h'" in msg
    step, again = caught(jaxpen.fit_stepwise, res.data, fix=jaxpen.EXAMPLE_FIXED, search="ode")
    assert again == []  # a Dataset already read is not judged again
    assert step.warnings[0] == msg and f"  - {msg}" in str(step)


def test_clean_data_adds_no_warning_to_the_fit():
    res, msgs = caught(jaxpen.fit, example(), fix=jaxpen.EXAMPLE_FIXED, search="ode")
    assert msgs == [] and not any("column '" in w for w in res.warnings)
