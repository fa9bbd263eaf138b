"""CSV loader and Dataset.from_columns: validation messages, unit warnings, round
trip, configuration ids, the shipped example.

No solver runs here: the loader is numpy only.
"""

import csv
import os
import warnings

import numpy as np
import pytest

from jaxpen._data.csvfile import load_csv, write_predictions
from jaxpen._data.drops import Dataset, UnitWarning, configuration_keys
from jaxpen._data.example import load_example
from jaxpen._data.values import DataError

SHIPPED = os.path.join(os.path.dirname(__file__), "..", "data", "spinning_sphere_reconstructed.csv")
HEADER = "d,rho,rho_g,phi,h,omega,delta"
ROW = "0.02,14920,2500,0.6,0.1,0,0.05"


def write(tmp_path, text, name="data.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def good(tmp_path, rows=(ROW, ROW), header=HEADER):
    return write(tmp_path, "\n".join([header, *rows]) + "\n")


def error(path):
    with pytest.raises(DataError) as e:
        load_csv(path)
    msg = str(e.value)
    assert str(path) in msg
    return msg


def test_minimal_file_defaults(tmp_path):
    ds = load_csv(good(tmp_path))
    assert ds.n == 2 and list(ds.lines) == [2, 3]
    assert ds.columns["sigma"] is None
    np.testing.assert_array_equal(ds.columns["g"], [9.81, 9.81])
    assert list(ds.group) == ["all", "all"] and ds.extra == {}
    for k in ("d", "rho", "rho_g", "phi", "h", "omega", "delta", "g"):
        assert ds.columns[k].dtype == np.float64 and ds.columns[k].shape == (2,)


def test_header_whitespace_optional_and_extra_columns(tmp_path):
    p = write(tmp_path, " note , d ,rho,rho_g,phi,h,omega,delta, sigma ,g,group\n"
                        "a,0.02,14920,2500,0.6,0.1,0,0.05,0.001,9.8,x\n"
                        "\n"  # blank lines are skipped, line numbers still count them
                        "b,0.03,7710,2500,0.6,0.2,5,0.06,0.002,9.8,y\n")
    ds = load_csv(p)
    assert ds.header[:2] == ["note", "d"] and list(ds.lines) == [2, 4]
    np.testing.assert_array_equal(ds.columns["sigma"], [0.001, 0.002])
    np.testing.assert_array_equal(ds.columns["g"], [9.8, 9.8])
    assert list(ds.group) == ["x", "y"] and ds.extra == {"note": ["a", "b"]}
    sub = ds.subset(ds.group == "y")
    assert sub.n == 1 and list(sub.lines) == [4] and sub.extra == {"note": ["b"]}
    assert sub.columns["omega"][0] == 5.0 and sub.columns["sigma"][0] == 0.002


@pytest.mark.parametrize("blank", [" , ,  ,,,,,,,, ", "\t,\xa0,,,,,,,,,\x1c"], ids=["spaces", "tab-nbsp-x1c"])
def test_a_row_of_blank_fields_is_skipped_as_a_blank_line_is(tmp_path, blank):
    # every line has the header's commas, so the file is split plainly first; its
    # blank row fails the numbers, and the csv path reads it as it reads blank lines
    rows = ["note,d,rho,rho_g,phi,h,omega,delta,sigma,g,group",
            "a,0.02,14920,2500,0.6,0.1,0,0.05,0.001,9.8,x", blank, "b,0.03,7710,2500,0.6,0.2,5,0.06,0.002,9.8,y"]
    ds = load_csv(write(tmp_path, "\n".join(rows) + "\n"))
    assert ds.n == 2 and list(ds.lines) == [2, 4] and ds.extra == {"note": ["a", "b"]}
    np.testing.assert_array_equal(ds.columns["omega"], [0.0, 5.0])


def test_missing_file(tmp_path):
    msg = error(tmp_path / "nope.csv")
    assert "cannot read" in msg


def test_empty_file(tmp_path):
    assert "empty file" in error(write(tmp_path, ""))


def test_header_without_rows(tmp_path):
    assert "no data rows" in error(write(tmp_path, HEADER + "\n"))


def test_missing_columns_all_listed(tmp_path):
    msg = error(good(tmp_path, header="d,rho,rho_g,phi,h", rows=["0.02,14920,2500,0.6,0.1"]))
    assert "line 1" in msg and "'omega'" in msg and "'delta'" in msg


# A header that is not the required names shows what was read, the delimiter
# assumed, and what looks wrong: another delimiter, names with units.
SEMICOLON_ROW = "0,02;14920;2500;0,6;0,1;0;0,05"  # a spreadsheet's export with decimal commas


@pytest.mark.parametrize("sep, name, row", [(";", "semicolon", SEMICOLON_ROW), ("\t", "tab", ROW.replace(",", "\t")),
                                            ("|", "vertical bar", ROW.replace(",", "|"))])
def test_another_delimiter_is_named_with_the_header_read(tmp_path, sep, name, row):
    msg = error(good(tmp_path, header=HEADER.replace(",", sep), rows=[row]))
    assert msg.startswith(f"{tmp_path / 'data.csv'}, line 1: missing required column(s) 'd', 'rho'"), msg
    assert f"Read as comma-delimited, the header has 1 column(s): {HEADER.replace(',', sep)!r}" in msg, msg
    assert f"it looks {name}-delimited ({sep!r} splits it into 'd', 'rho', 'rho_g', 'phi', 'h', 'omega', 'delta')" \
        in msg, msg
    assert "save the file with commas between the columns and '.' as the decimal point" in msg, msg
    assert "units" not in msg


def test_unit_suffixes_are_named_with_the_columns_they_stand_for(tmp_path):
    header = "d[m],rho (kg/m^3),rho_g [kg/m^3],phi,h_m,omega rad/s,delta_mm"
    msg = error(good(tmp_path, header=header, rows=[ROW]))
    assert "line 1: missing required column(s) 'd', 'rho', 'rho_g', 'h', 'omega', 'delta'" in msg, msg
    assert "Read as comma-delimited, the header has 7 column(s): 'd[m]', 'rho (kg/m^3)'" in msg, msg
    assert ("names carry units ('d[m]' is 'd', 'rho (kg/m^3)' is 'rho', 'rho_g [kg/m^3]' is 'rho_g', 'h_m' is 'h', "
            "'omega rad/s' is 'omega', 'delta_mm' is 'delta'): name the columns without units; values are read in "
            "SI units (d in m, rho in kg/m^3, rho_g in kg/m^3, h in m, omega in rad/s, delta in m)") in msg, msg
    assert "delimited (" not in msg  # no other delimiter reads it better
    # both at once: a semicolon file with units
    msg = error(good(tmp_path, header="d (m);" + HEADER.replace(",", ";")[2:], rows=[SEMICOLON_ROW]))
    assert "it looks semicolon-delimited" in msg and "names carry units ('d (m)' is 'd')" in msg, msg


def test_a_header_short_of_a_column_gets_no_false_hint(tmp_path):
    # delta_pred (a predictions file) is not delta with a unit; the header is comma-delimited
    msg = error(good(tmp_path, header="d,rho,rho_g,phi,h,omega,delta_pred", rows=[ROW]))
    assert msg.endswith("line 1: missing required column(s) 'delta' (required: d, rho, rho_g, phi, h, omega, delta). "
                        "Read as comma-delimited, the header has 7 column(s): 'd', 'rho', 'rho_g', 'phi', 'h', "
                        "'omega', 'delta_pred'"), msg


def test_columns_given_with_units_say_so():
    cols = {("d [m]" if k == "d" else k): v for k, v in columns().items()}
    with pytest.raises(DataError) as e:
        Dataset.from_columns(cols)
    msg = str(e.value)
    assert msg.startswith("<columns>: missing required column(s) 'd'") and "The columns given are named 'group', " \
        in msg and "names carry units ('d [m]' is 'd')" in msg and "delimited" not in msg, msg


def test_duplicate_column(tmp_path):
    msg = error(good(tmp_path, header=HEADER + ", h", rows=[ROW + ",0.1"]))
    assert "line 1, column 'h'" in msg and "duplicate" in msg


def test_wrong_field_count(tmp_path):
    msg = error(good(tmp_path, rows=[ROW, ROW + ",7"]))
    assert "line 3" in msg and "8 fields" in msg


def test_unclosed_quote_is_refused_not_swallowing_rows(tmp_path):
    # without a strict reader the quote would take every later row into one field
    msg = error(good(tmp_path, rows=[ROW + ",a", ROW + ',"note', ROW + ",b", ROW + ",c"], header=HEADER + ",note"))
    assert "line 3" in msg and "never closed" in msg


def test_non_utf8_byte_names_its_line(tmp_path):
    p = tmp_path / "latin1.csv"
    p.write_bytes((HEADER + ",note\n" + ROW + ",ok\n" + ROW + ",caf\xe9\n").encode("latin-1"))
    msg = error(p)
    assert "latin1.csv, line 3" in msg and "0xe9" in msg and "not UTF-8" in msg


def row_with(col, value, header=HEADER, row=ROW):
    names = header.split(",")
    vals = row.split(",")
    vals[names.index(col)] = value
    return ",".join(vals)


@pytest.mark.parametrize(
    "col, value, expect",
    [
        ("phi", "1.3", "1.3 is not in (0, 1)"),
        ("phi", "0", "0 is not in (0, 1)"),
        ("d", "0", "0 is not > 0"),
        ("rho", "-5", "-5 is not > 0"),
        ("rho_g", "0", "0 is not > 0"),
        ("h", "-0.1", "-0.1 is not >= 0"),
        ("delta", "0", "0 is not > 0"),
        ("d", "abc", "'abc' is not a number"),
        ("delta", "", "empty value"),
        ("rho", "nan", "nan is not a finite number"),
        ("omega", "inf", "inf is not a finite number"),
    ],
)
def test_bad_value_names_line_and_column(tmp_path, col, value, expect):
    msg = error(good(tmp_path, rows=[ROW, ROW, row_with(col, value)]))
    assert f"data.csv, line 4, column '{col}': {expect}" in msg


@pytest.mark.parametrize(
    "col, value, expect",
    [("sigma", "0", "0 is not > 0"), ("sigma", "", "empty value"), ("g", "-9.81", "-9.81 is not > 0"),
     ("g", "NaN", "NaN is not a finite number")],
)
def test_bad_optional_value(tmp_path, col, value, expect):
    header, row = HEADER + ",sigma,g", ROW + ",0.001,9.81"
    msg = error(good(tmp_path, header=header, rows=[row_with(col, value, header, row)]))
    assert f"line 2, column '{col}': {expect}" in msg


def test_spin_without_drop_height(tmp_path):
    ok = row_with("h", "0")  # h = 0, omega = 0 is a sphere laid on the bed: fine
    assert load_csv(good(tmp_path, rows=[ok])).n == 1
    msg = error(good(tmp_path, rows=[ok, row_with("omega", "3", row=ok)]))
    assert "line 3, column 'omega'" in msg and "undefined" in msg


def test_empty_group_label(tmp_path):
    msg = error(good(tmp_path, header=HEADER + ",group", rows=[ROW + ",a", ROW + ", "]))
    assert "line 3, column 'group'" in msg


def test_unknown_spin_law(tmp_path):
    with pytest.raises(ValueError, match="unknown spin_law"):
        load_csv(good(tmp_path), spin_law="nope")


# The column is judged whole: the first row (ROW, in SI) is implausible in mm for d
# (0.02 mm) and delta (delta / d), and in g/cm^3 for the densities.
@pytest.mark.parametrize(
    "col, value, word",
    [("d", "20", "20 (2 of 3 rows above 0.5 m; plausible: d from 0.2 mm to 0.5 m); the whole column is "
                 "plausible in cm: give d in m"),
     ("h", "100", "100 (2 of 3 rows above 10 m; plausible: h from 0 to 10 m); the whole column is plausible in "
                  "cm or mm: give h in m"),
     ("delta", "5", "5 (2 of 3 rows above 1 m or with delta / d above 20; plausible: delta from 10 um to 1 m, "
                    "delta / d from 0.01 to 20); the whole column is plausible in cm: give delta in m"),
     ("rho", "7.8", "7.8 (2 of 3 rows below 50 kg/m^3; plausible: rho from 50 to 25000 kg/m^3); no one unit makes "
                    "the whole column plausible, but these rows alone are plausible in g/cm^3"),
     ("rho_g", "2.5", "these rows alone are plausible in g/cm^3: check the units of rho_g (expected in kg/m^3)")],
)
def test_unit_warning(tmp_path, col, value, word):
    bad = row_with(col, value)
    p = good(tmp_path, rows=[ROW, bad, bad])
    with pytest.warns(UnitWarning) as rec:
        load_csv(p)
    msgs = [str(w.message) for w in rec if issubclass(w.category, UnitWarning)]
    assert len(msgs) == 1  # one per column, at its first offending line
    assert f"{p}, line 3, column '{col}'" in msgs[0] and word in msgs[0]


def test_one_unit_warning_per_column(tmp_path):
    with pytest.warns(UnitWarning) as rec:
        load_csv(good(tmp_path, rows=["20,7.8,2500,0.6,100,0,50"]))
    cols = sorted(str(w.message).split("column ")[1].split(":")[0] for w in rec)
    assert cols == ["'d'", "'delta'", "'h'", "'rho'"]


def test_write_predictions_round_trip(tmp_path):
    text = ("group,d,rho,rho_g,phi,h,omega,delta,source,comment\n"
            "a,0.020,14920,2500,0.6,0.1,0,5.0e-2,fig2,\"x, quoted\"\n"
            "a,0.020,14920,2500,0.6,0.1,2,0.051,fig4,\n"
            "b,0.03,7710,2500,0.6,0.2,0,0.06,dem,z\n")
    ds = load_csv(write(tmp_path, text))
    assert ds.extra == {"source": ["fig2", "fig4", "dem"], "comment": ["x, quoted", "", "z"]}
    pred = np.array([0.049, 0.05, 0.061])
    out = tmp_path / "pred.csv"
    write_predictions(out, ds, pred, ds.columns["delta"] - pred, {"delta_stderr": np.full(3, 1e-4)})
    with open(out, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ds.header + ["delta_pred", "residual", "delta_stderr"]
    assert len(rows) - 1 == ds.n
    original = list(csv.reader(text.splitlines()))
    for got, want in zip(rows[1:], original[1:]):
        assert got[:len(want)] == want  # values exactly as read, e.g. "0.020", "5.0e-2"
    np.testing.assert_array_equal([float(r[-3]) for r in rows[1:]], pred)
    # the written file is itself a valid data set with its extras kept
    again = load_csv(out)
    assert again.n == ds.n and list(again.extra) == ["source", "comment", "delta_pred", "residual", "delta_stderr"]


def test_write_predictions_checks(tmp_path):
    ds = load_csv(good(tmp_path))
    with pytest.raises(ValueError, match="shape"):
        write_predictions(tmp_path / "o.csv", ds, np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="already"):
        write_predictions(tmp_path / "o.csv", ds, np.zeros(2), np.zeros(2), {"delta": np.zeros(2)})


def test_write_predictions_hand_built(tmp_path):
    ds = load_csv(good(tmp_path))
    bare = Dataset(ds.path, ds.columns, ds.group, ds.extra, ds.header, ds.lines)
    out = tmp_path / "o.csv"
    write_predictions(out, bare, np.ones(2), np.zeros(2))
    back = load_csv(out)
    np.testing.assert_array_equal(back.columns["d"], ds.columns["d"])


def test_configuration_keys(tmp_path):
    rows = [
        "a,0.02,14920,2500,0.6,0.1,0,0.05",
        "a,0.02,14920,2500,0.6,0.1,5,0.051",          # same configuration, other omega
        "b,0.02,14920,2500,0.6,0.1,0,0.05",           # other group
        "a,0.02,14920,2500,0.6,0.2,0,0.06",           # other h
        "a,0.020000000000001,14920,2500,0.6,0.1,0,0.05",  # float noise below 12 digits
        "a,0.0200001,14920,2500,0.6,0.1,0,0.05",      # a real difference
    ]
    ds = load_csv(good(tmp_path, header="group," + HEADER, rows=rows))
    assert list(configuration_keys(ds)) == [0, 0, 1, 2, 0, 3]


def test_shipped_data_loads():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no unit warnings either
        ds = load_csv(SHIPPED)
    assert set(ds.group) == {"experiment", "dem"}
    src = np.array(ds.extra["source"])
    assert {s: int((src == s).sum()) for s in ("fig2", "fig4", "dem")} == {"fig2": 40, "fig4": 42, "dem": 10}
    assert ds.columns["sigma"] is not None
    # every spinning row pairs with an omega = 0 row of its configuration
    keys = configuration_keys(ds)
    ref = set(keys[ds.columns["omega"] == 0])
    assert set(keys) == ref


def test_example_is_the_shipped_file():
    """load_example's values are those Python's own csv module reads from the file in
    data/, row by row (an independent reader)."""
    with open(SHIPPED, newline="", encoding="utf-8-sig") as f:
        rows = [r for r in csv.DictReader(f) if any(v.strip() for v in r.values())]
    ds = load_example()
    assert ds.n == len(rows) and ds.row_label(0) == "line 2"
    for k in ("d", "rho", "rho_g", "phi", "h", "omega", "delta", "sigma"):
        np.testing.assert_array_equal(ds.columns[k], [float(r[k]) for r in rows], err_msg=k)
    assert ds.group.tolist() == [r["group"] for r in rows]


# Dataset.from_columns: the same data as a file, given as columns.

COLUMNS_CSV = ("group,d,rho,rho_g,phi,h,omega,delta,sigma,note\n"
               "a,0.02,14920,2500,0.6,0.1,0,0.05,0.001,x\n"
               "a,0.02,14920,2500,0.6,0.1,4,0.052,0.001,\n"
               "b,0.03,7710,2500,0.6,0.2,0,0.06,0.002,z\n")


def columns():
    """COLUMNS_CSV as columns of mixed kinds: lists, arrays, ints, numpy scalars."""
    return {
        "group": ["a", "a", "b"],
        "d": np.array([0.02, 0.02, 0.03]),
        "rho": [14920, 14920, 7710],
        "rho_g": np.full(3, 2500, dtype=np.int64),
        "phi": [np.float64(0.6), 0.6, 0.6],
        "h": (0.1, 0.1, 0.2),
        "omega": np.array([0, 4, 0]),
        "delta": [0.05, 0.052, 0.06],
        "sigma": [0.001, 0.001, 0.002],
        "note": ["x", "", "z"],
    }


class Frame:
    """What from_columns may use of a pandas DataFrame, which is no dict: keys()
    and [name]."""

    def __init__(self, cols):
        self.keys, self._cols = lambda: list(cols), cols

    def __getitem__(self, k):
        return np.asarray(self._cols[k])


def assert_same(ds, ref):
    assert ds.header == ref.header and ds.n == ref.n
    assert set(ds.columns) == set(ref.columns)
    for k, v in ref.columns.items():
        if v is None:
            assert ds.columns[k] is None
        else:
            assert ds.columns[k].dtype == np.float64
            np.testing.assert_array_equal(ds.columns[k], v)
    np.testing.assert_array_equal(ds.group, ref.group)
    assert ds.extra == ref.extra


def test_from_columns_equals_load_csv(tmp_path):
    ref = load_csv(write(tmp_path, COLUMNS_CSV))
    cols = columns()
    for given in (cols, Frame(cols)):
        ds = Dataset.from_columns(given)
        assert_same(ds, ref)
        assert ds.path == "<columns>" and ds.text is None
        assert [ds.row_label(i) for i in range(3)] == ["index 0", "index 1", "index 2"]
        assert [ref.row_label(i) for i in range(3)] == ["line 2", "line 3", "line 4"]
    sub = Dataset.from_columns(cols).subset([2])
    assert sub.row_label(0) == "index 2" and sub.extra == {"note": ["z"]}  # labels name the original rows


def test_from_columns_defaults_text_and_copies():
    cols = {k: v for k, v in columns().items() if k in HEADER.split(",")}
    cols["d"] = [" 0.02", "2e-2", "0.03"]  # text is parsed as in a file
    ds = Dataset.from_columns(cols, name="mine")
    np.testing.assert_array_equal(ds.columns["d"], [0.02, 0.02, 0.03])
    np.testing.assert_array_equal(ds.columns["g"], [9.81] * 3)
    assert ds.columns["sigma"] is None and list(ds.group) == ["all"] * 3 and ds.extra == {}
    a = np.array([0.05, 0.052, 0.06])
    ds = Dataset.from_columns({**cols, "delta": a})
    a[0] = 1.0
    assert ds.columns["delta"][0] == 0.05 and not ds.columns["delta"].flags.writeable


def test_from_columns_unmeasured():
    cols = {k: v for k, v in columns().items() if k != "delta"}
    assert Dataset.from_columns(cols, measured=False).columns["delta"] is None
    with pytest.raises(DataError, match="missing required column.*'delta'"):
        Dataset.from_columns(cols)


def with_value(col, value, row=2):
    cols = columns()
    cols[col] = list(cols[col])
    cols[col][row] = value
    return cols


@pytest.mark.parametrize(
    "cols, expect",
    [
        (with_value("d", "abc"), "index 2, column 'd': 'abc' is not a number"),
        (with_value("d", None), "index 2, column 'd': None (NoneType) is not a number"),
        (with_value("delta", ""), "index 2, column 'delta': empty value"),
        (with_value("rho", float("nan")), "index 2, column 'rho': nan is not a finite number"),
        (with_value("omega", np.inf), "index 2, column 'omega': inf is not a finite number"),
        (with_value("sigma", -np.inf), "index 2, column 'sigma': -inf is not a finite number"),
        (with_value("h", -0.1), "index 2, column 'h': -0.1 is not >= 0"),
        (with_value("rho", -5), "index 2, column 'rho': -5 is not > 0"),
        (with_value("d", 0), "index 2, column 'd': 0 is not > 0"),
        (with_value("phi", 1.3), "index 2, column 'phi': 1.3 is not in (0, 1)"),
        (with_value("phi", np.float64(0.0)), "index 2, column 'phi': 0.0 is not in (0, 1)"),
        (with_value("omega", True), "index 2, column 'omega': True is a boolean, not a number"),
        ({**columns(), "omega": np.array([False, True, False])}, "index 0, column 'omega': False is a boolean"),
        (with_value("group", " "), "index 2, column 'group': empty group label"),
        (with_value("group", 3), "index 2, column 'group': 3 (int) is not a text label"),
        ({**columns(), "h": [0.1, 0.1]}, "index 2, column 'h': 2 values, column 'group' has 3"),
        ({**columns(), "note": [1, 2, 3, 4]}, "index 3, column 'note': 4 values, column 'group' has 3"),
        ({**columns(), "d": 0.02}, "column 'd': expected a 1-d column of values, got float of shape ()"),
        ({**columns(), "d": np.ones((3, 1))}, "column 'd': expected a 1-d column of values"),
        ({k: v for k, v in columns().items() if k != "rho"}, "missing required column(s) 'rho'"),
        ({k: [] for k in columns()}, "<columns>: no rows"),
        ({}, "missing required column(s) 'd', 'rho', 'rho_g', 'phi', 'h', 'omega', 'delta'"),
        ({**columns(), 0: [1, 2, 3]}, "column name 0 is not text"),
        ({**columns(), " d": [1, 2, 3]}, "column 'd': duplicate column name"),
    ],
)
def test_from_columns_bad_input_names_index_and_column(cols, expect):
    with pytest.raises(DataError) as e:
        Dataset.from_columns(cols)
    assert str(e.value).startswith("<columns>") and expect in str(e.value)


def test_from_columns_spin_without_drop_height():
    cols = with_value("h", 0.0, row=0)  # omega = 0 there: fine
    assert Dataset.from_columns(cols).n == 3
    with pytest.raises(DataError, match=r"index 1, column 'omega': omega = 4 rad/s with h = 0.*undefined"):
        Dataset.from_columns(with_value("h", 0, row=1))


def test_from_columns_names_and_types():
    with pytest.raises(DataError, match=r"^run 7, index 0, column 'd'"):
        Dataset.from_columns(with_value("d", -1.0, row=0), name="run 7")
    with pytest.raises(TypeError, match="expected a mapping"):
        Dataset.from_columns([columns()])


def test_from_columns_unit_warning():
    with pytest.warns(UnitWarning) as rec:
        Dataset.from_columns(with_value("d", 20, row=1))
    (w,) = [w for w in rec if issubclass(w.category, UnitWarning)]
    assert "<columns>, index 1, column 'd': 20 (1 of 3 rows above 0.5 m" in str(w.message)
    assert w.filename == __file__  # points at the caller, as load_csv's does


def test_write_predictions_from_columns(tmp_path):
    ds = Dataset.from_columns(columns())
    pred = np.array([0.049, 0.05, 0.061])
    out = tmp_path / "pred.csv"
    write_predictions(out, ds, pred, ds.columns["delta"] - pred)
    back = load_csv(out)
    assert back.header == ds.header + ["delta_pred", "residual"]
    assert list(back.group) == ["a", "a", "b"] and back.extra["note"] == ["x", "", "z"]
    for k in ("d", "rho", "phi", "omega", "delta", "sigma"):
        np.testing.assert_array_equal(back.columns[k], ds.columns[k])
    np.testing.assert_array_equal([float(x) for x in back.extra["delta_pred"]], pred)


def test_write_predictions_without_residual(tmp_path):
    ds = load_csv(good(tmp_path, header="d,rho,rho_g,phi,h,omega", rows=["0.02,14920,2500,0.6,0.1,0"] * 2),
                  measured=False)
    out = tmp_path / "pred.csv"
    write_predictions(out, ds, np.array([0.05, 0.06]), None, {"delta_stderr": np.full(2, 1e-4)})
    with open(out, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ds.header + ["delta_pred", "delta_stderr"]  # no residual column
    assert [float(r[-2]) for r in rows[1:]] == [0.05, 0.06]


# ---- bounded input: nothing is read that could block, never end or fill the memory

@pytest.mark.parametrize("kind", ["character device", "named pipe", "folder"])
def test_special_files_are_refused_before_reading(tmp_path, kind):
    import jaxpen

    path = {"character device": "/dev/zero", "folder": str(tmp_path)}.get(kind)
    if kind == "named pipe":
        path = str(tmp_path / "pipe")
        os.mkfifo(path)  # opening it for reading would block until a writer came
    with pytest.raises(DataError, match=rf"{path}: is (a|an) {kind}.*not a regular file"):
        load_csv(path)
    with pytest.raises(ValueError, match=rf"{path}: is (a|an) {kind}"):
        jaxpen.FitResult.from_json(path)


def test_a_file_over_the_input_limit_is_refused_naming_the_setting(tmp_path, monkeypatch):
    path = tmp_path / "big.csv"
    path.write_text("d,rho,rho_g,phi,h,omega,delta\n" + "0.02,7800,2500,0.6,0.1,0,0.04\n" * 10)
    assert load_csv(path).n == 10
    monkeypatch.setenv("JAXPEN_MAX_INPUT_BYTES", str(path.stat().st_size - 1))
    with pytest.raises(DataError, match=r"big.csv: is larger than the input limit of \d+ bytes; set "
                                         r"JAXPEN_MAX_INPUT_BYTES"):
        load_csv(path)
    monkeypatch.setenv("JAXPEN_MAX_INPUT_BYTES", "1e9")
    with pytest.raises(DataError, match="must be a whole number of bytes"):
        load_csv(path)


def test_a_failed_write_names_its_file(tmp_path):
    import errno

    from jaxpen._files.io import atomic_open

    target = tmp_path / "fit.json"
    with pytest.raises(OSError) as e, atomic_open(target) as f:
        f.write("{")
        raise OSError(errno.ENOSPC, "No space left on device")  # as a full disk's write does
    assert e.value.filename == str(target) and e.value.errno == errno.ENOSPC
    assert list(tmp_path.iterdir()) == []  # no partial file, no .part left


# ---- the bed's own limits: its floor and its side walls -------------------------------

def test_a_depth_at_the_beds_floor_is_refused_naming_its_line(tmp_path):
    rows = [ROW + ",0.2,0.14", "0.02,14920,2500,0.6,0.3,0,0.09,0.09,0.14", ROW + ",0.2,0.14"]
    msg = error(good(tmp_path, rows, HEADER + ",bed_depth,container_d"))
    assert "line 3, column 'delta': delta = 0.09 m reaches the bed's floor (bed_depth = 0.09 m)" in msg
    assert "1 of the 3 rows" in msg
    msg = error(good(tmp_path, [ROW + ",0.2,0.02"], HEADER + ",bed_depth,container_d"))
    assert "line 2, column 'container_d': container_d = 0.02 m is not wider than the sphere (d = 0.02 m)" in msg
    msg = error(good(tmp_path, [ROW + ",-0.2"], HEADER + ",bed_depth"))
    assert "line 2, column 'bed_depth': -0.2 is not > 0" in msg


def test_a_container_under_five_sphere_diameters_warns_and_the_warning_stays_with_the_data(tmp_path):
    from jaxpen._data.bed import ConfinementWarning

    # D/d = 7 (free), 4.67 (the paper's 30 mm sphere in its 140 mm container), 4.67
    rows = [ROW + ",0.14", "0.03,7710,2500,0.6,0.1,0,0.05,0.14", "0.03,7710,2500,0.6,0.2,0,0.06,0.14"]
    with pytest.warns(ConfinementWarning, match=r"line 3, column 'container_d': container_d / d = 4.67 < 5 in 2 of"):
        ds = load_csv(good(tmp_path, rows, HEADER + ",container_d"))
    assert len(ds.warnings) == 1 and "Seguin, Bertho and Gondret 2008" in ds.warnings[0]
    assert ds.subset([0, 2]).warnings == ds.warnings
    np.testing.assert_array_equal(ds.columns["container_d"], [0.14] * 3)
    assert ds.columns["bed_depth"] is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # D/d >= 5 everywhere: no warning
        assert load_csv(good(tmp_path, [ROW + ",0.1"], HEADER + ",container_d")).warnings == ()
