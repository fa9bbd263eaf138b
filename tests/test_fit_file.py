"""fit.json has one source of truth: every hand edit that would make readers
disagree, or bring a value a fit cannot have, is refused naming its key."""

import copy
import json

import numpy as np
import pytest

import jaxpen


@pytest.fixture(scope="module")
def fit_dict(noisy_fit, tmp_path_factory):
    path = tmp_path_factory.mktemp("fitjson") / "fit.json"
    noisy_fit.to_json(path)
    return json.loads(path.read_text())


def _edited(d, edit):
    d = copy.deepcopy(d)
    edit(d)
    return d


def _set_row(d, column, i, v):
    d["data"]["columns"][column][i] = v


EDITS = [
    ("a covariance of the wrong shape", lambda d: d.update(covariance=[[1.0]]),
     r"key 'covariance': has shape \(1, 1\)"),
    ("values one entry short", lambda d: d["values"].pop(), r"key 'values': has shape \(4,\), expected \(5,\)"),
    ("a NaN Kv", lambda d: d["values"].__setitem__(0, None), r"key 'values\[0\]': Kv\[A\] = nan must be finite"),
    ("a negative C", lambda d: d["values"].__setitem__(4, -0.05), r"key 'values\[4\]': C = -0.05 must be finite"),
    ("Kv edited in the readable section", lambda d: d["groups"]["A"]["Kv"].__setitem__("value", 0.5),
     r"key 'groups.A.Kv.value': 0.5 disagrees with the arrays"),
    ("a stderr edited in the readable section", lambda d: d["shared"]["C"].__setitem__("stderr", 1.0),
     r"key 'shared.C.stderr': 1.0 disagrees"),
    ("a covariance whose diagonal is not the stderr", lambda d: d["covariance"][0].__setitem__(0, 1.0),
     r"key 'covariance': its diagonal is not the square of 'stderr'"),
    ("a drop of the embedded data with d = -1", lambda d: _set_row(d, "d", 3, -1.0),
     r"its data, index 3, column 'd'"),
]


@pytest.mark.parametrize("what,edit,msg", EDITS, ids=[e[0] for e in EDITS])
def test_a_hand_edit_is_refused_naming_its_key(fit_dict, tmp_path, what, edit, msg):
    path = tmp_path / "fit.json"
    path.write_text(json.dumps(_edited(fit_dict, edit)))
    with pytest.raises(ValueError, match=msg):
        jaxpen.FitResult.from_json(path)


def test_an_unedited_file_reads_back_the_fit(noisy_fit, fit_dict):
    back = jaxpen.FitResult.from_dict(fit_dict)
    np.testing.assert_array_equal(back.values, noisy_fit.values)
    np.testing.assert_array_equal(back.covariance, noisy_fit.covariance)


@pytest.mark.parametrize("table", [255, 0], ids=["tables", "no-tables"])
def test_packed_arrays_read_back_exactly_and_stay_checked(noisy_fit, tmp_path, monkeypatch, table):
    """Above PACK_MIN drops the per-drop arrays are base64 float64, or a table and a
    uint8 index where they hold at most 255 distinct values: the same numbers, NaN
    included, and an edited drop still meets the CSV's checks (its digest no longer
    matches)."""
    import base64

    from jaxpen._fit import fit_file as _fit_file

    monkeypatch.setattr(_fit_file, "PACK_MIN", 8)
    monkeypatch.setattr(_fit_file, "_TABLE", table)  # 0: every array dense
    d = noisy_fit.to_dict()
    kinds = {"float64", "uint8"} if table else {"float64"}
    assert all(set(d[k]) == kinds for k in ("residuals", "predicted")) and set(d["data"]["columns"]["d"]) == kinds
    back = jaxpen.FitResult.from_dict(json.loads(json.dumps(d)))
    for k in ("residuals", "predicted", "predicted_stderr", "values", "covariance"):
        np.testing.assert_array_equal(getattr(back, k), getattr(noisy_fit, k))
    for k, v in noisy_fit.data.columns.items():
        if v is not None:
            np.testing.assert_array_equal(back.data.columns[k], v)
    np.testing.assert_array_equal(back.data.lines, noisy_fit.data.lines)
    np.testing.assert_array_equal(back.data.group, noisy_fit.data.group)
    np.testing.assert_array_equal(back.predict().depth, noisy_fit.predict().depth)

    # a group index that points past the labels table is refused, as a damaged file
    index = np.frombuffer(base64.b64decode(d["data"]["group"]["int64"]), "<i8").copy()
    index[0] = len(d["data"]["group"]["labels"])
    damaged = copy.deepcopy(d)
    damaged["data"]["group"]["int64"] = base64.b64encode(index.tobytes()).decode()
    with pytest.raises(ValueError, match=r"not a complete jaxpen fit.json \(IndexError"):
        jaxpen.FitResult.from_dict(damaged)

    col = _fit_file.unpack(d["data"]["columns"]["h"]).copy()
    col[3] = -1.0
    edited = copy.deepcopy(d)
    edited["data"]["columns"]["h"] = {"float64": base64.b64encode(col.tobytes()).decode()}
    with pytest.raises(ValueError, match=r"its data, index 3, column 'h'"):
        jaxpen.FitResult.from_dict(edited)
    if not table:
        return
    # a table's index past its values is refused, naming what is wrong
    values = np.frombuffer(base64.b64decode(d["data"]["columns"]["d"]["float64"]), "<f8")
    index = np.frombuffer(base64.b64decode(d["data"]["columns"]["d"]["uint8"]), "u1").copy()
    index[3] = values.size
    edited = copy.deepcopy(d)
    edited["data"]["columns"]["d"]["uint8"] = base64.b64encode(index.tobytes()).decode()
    with pytest.raises(ValueError, match=r"a tabled array whose index reaches 2, past its 2 values"):
        jaxpen.FitResult.from_dict(edited)
    # a file of layout version 1 (no tables) is still read
    d1 = {**noisy_fit.to_dict(), "version": 1}
    np.testing.assert_array_equal(jaxpen.FitResult.from_dict(d1).values, noisy_fit.values)


@pytest.mark.parametrize("a", [[0.0, -0.0, 1.0], [1.0, np.nan, 1.0, 2.0], np.arange(300.0), [2.0, 3.0, 2.0, 2.0]],
                         ids=["signed-zeros", "nan", "300-distinct", "two-values"])
def test_a_packed_array_is_its_bits(a):
    from jaxpen._fit.fit_file import pack, unpack

    a = np.asarray(a, dtype=np.float64)
    back = unpack(json.loads(json.dumps(pack(a))))
    assert back.dtype == np.float64 and np.array_equal(back.view(np.int64), a.view(np.int64))
