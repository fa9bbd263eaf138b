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
    ("a covariance of the wrong shape", lambda d: d.update(covariance=[[1.0]]), r"key 'covariance': has shape \(1, 1\)"),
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
