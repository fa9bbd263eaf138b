"""fit.json on disk: the mapping a fit writes, its compact per-drop arrays, and the checks it passes on load.

fit.json's arrays (`values`, `stderr`, `covariance`, ...) are what every reader
uses; its `groups` and `shared` sections are a readable copy of them. A file whose
copy disagrees with its arrays (a hand edit seen by one reader and not another),
whose arrays have the wrong shape, or whose values lie outside their parameter's
range is refused with a message that names the key.

Above PACK_MIN drops the per-drop arrays (the data's columns and line numbers, the
residuals and predictions) are stored as base64 of their little-endian float64 or
int64 bytes, `{"float64": "..."}`, exact and about half the size of their text; an
array of at most 255 distinct values (a sphere's d, the drop heights of a sweep,
the predictions of repeated conditions) as the table of those values and a uint8
index into it, `{"float64": "<the table>", "uint8": "<the index>"}` (so too the
group labels, with an int64 index), and the data's text as read is not kept (its
values are). Layout version 1 (no tables) is still read. `data_sha256` is the SHA-256
of the data section as written: data that still match it are those the fit read
(and checked) from its CSV; any other data pass the CSV's checks again on load.
"""

import base64
import dataclasses
import hashlib
import json
import math
import warnings

import numpy as np

from .._data.drops import Dataset
from .._data.values import DataError
from .._files.io import check_header, json_safe
from .._inference.params import PER_GROUP, Layout
from .records import ChiPoints, records

FORMAT = "jaxpen-fit"  # fit.json "format"; "version" counts changes of its layout
VERSION = 2  # 2: the tabled arrays

_SAME = 1e-12  # relative: the readable copy is written from the arrays, so equal to rounding of repr


def _fail(key, what):
    raise ValueError(f"key {key!r}: {what}")


PACK_MIN = 4096  # drops above which the per-drop arrays are packed
_KINDS = {"float64": "<f8", "int64": "<i8"}


_TABLE = 255  # distinct values up to which a float array is a table and a uint8 index


def _b64(a, dtype):
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def pack(a, kind="float64"):
    """A 1-D array as {kind: base64 of its little-endian bytes}; a float array of
    few distinct values as the table of them and a uint8 index into it."""
    if kind == "float64":
        a = np.ascontiguousarray(a, dtype=np.float64)
        table, index = np.unique(a, return_inverse=True)
        # exact to the bit: np.unique takes -0.0 for 0.0 (and NaNs for one another)
        if table.size <= _TABLE and np.array_equal(table[index].view(np.int64), a.view(np.int64)):
            return {"float64": _b64(table, "<f8"), "uint8": _b64(index, "u1")}
    return {kind: _b64(a, _KINDS[kind])}


def unpack(v):
    """The array a `pack` entry holds (a numpy array), or v unchanged."""
    if not isinstance(v, dict) or not (set(v) == {"float64", "uint8"} or len(v) == 1 and next(iter(v)) in _KINDS):
        return v
    try:
        # not validated here: a damaged array fails its shape check, or the data's digest
        arrays = {k: np.frombuffer(base64.b64decode(s), dtype=_KINDS.get(k, "u1")) for k, s in v.items()}
    except (ValueError, TypeError) as e:
        raise ValueError(f"a packed {'/'.join(v)} array that does not decode ({e})") from None
    if "uint8" not in arrays:
        return arrays[next(iter(arrays))]
    table, index = arrays["float64"], arrays["uint8"]
    if index.size and index.max() >= table.size:
        raise ValueError(f"a tabled array whose index reaches {int(index.max())}, past its {table.size} values")
    return table[index]


def group_table(data):
    """(sorted group labels, each drop's index into them) of a Dataset."""
    labels, index = np.unique(data.group, return_inverse=True)
    return labels.tolist(), index


def data_digest(data, groups=None):
    """The SHA-256 of a Dataset's contents: its values' bytes and the rest as JSON,
    whatever form fit.json stores them in. groups: its `group_table`, if known."""
    labels, index = group_table(data) if groups is None else groups
    h = hashlib.sha256()
    rest = {"path": data.path, "header": list(data.header), "row_kind": data.row_kind,
            "warnings": list(data.warnings), "extra": data.extra,
            "text": None if data.text is None else dict(data.text), "columns": sorted(data.columns)}
    h.update(json.dumps(rest, sort_keys=True, default=list).encode())
    for k in sorted(data.columns):
        if data.columns[k] is not None:
            h.update(np.ascontiguousarray(data.columns[k], dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(data.lines, dtype="<i8").tobytes())
    h.update(json.dumps(labels).encode())
    h.update(np.ascontiguousarray(index, dtype="<i8").tobytes())
    return h.hexdigest()


def packed(out, data, per_drop):
    """The fit.json mapping `out` with the data section of the Dataset `data` and
    the per-drop arrays {key: (N,) array}, packed above PACK_MIN drops, and the
    data section's `data_sha256`."""
    section = data.to_dict()
    groups = group_table(data)
    if data.n > PACK_MIN:
        section["columns"] = {k: None if v is None else pack(v) for k, v in data.columns.items()}
        section["lines"] = pack(data.lines, "int64")
        section["group"] = {"labels": groups[0], **pack(groups[1], "int64")}
        section["text"] = None
        data = dataclasses.replace(data, text=None)  # the digest is of what the file holds
        out.update({k: pack(v) for k, v in per_drop.items()})
    out["data"] = section
    out["data_sha256"] = data_digest(data, groups)
    return out


def _array(d, key, shape):
    """d[key] as a float array (None -> NaN) of the given shape."""
    try:
        v = unpack(d[key])
        a = v.astype(float) if isinstance(v, np.ndarray) else np.array(
            [math.nan if x is None else x for x in np.ravel(np.array(v, dtype=object))],
            dtype=float).reshape(np.shape(np.array(v, dtype=object)))
    except (TypeError, ValueError) as e:
        _fail(key, f"not an array of numbers ({e})")
    if a.shape != shape:
        _fail(key, f"has shape {a.shape}, expected {shape} for these parameters and data")
    return a


def _agree(key, copy, value):
    if copy is None and not math.isfinite(value):
        return
    if copy is None or not math.isclose(float(copy), value, rel_tol=_SAME, abs_tol=0.0):
        _fail(key, f"{copy!r} disagrees with the arrays' {value!r}; the readable sections are a copy of "
                          "'values' and 'stderr', which every reader uses: edit those (or refit)")


def checked_arrays(d, layout: Layout, data: Dataset):
    """The arrays of a fit.json mapping d, checked against its layout and data:
    {key: numpy array}. ValueError naming the key otherwise."""
    P, N = len(layout.names), data.n
    out = {k: _array(d, k, (P,)) for k in ("values", "stderr")}
    out.update({k: _array(d, k, (P, P)) for k in ("covariance", "correlation")})
    out.update({k: _array(d, k, (N,)) for k in ("residuals", "predicted", "predicted_stderr")})
    values, stderr, cov = out["values"], out["stderr"], out["covariance"]
    for j, (name, (lo, hi)) in enumerate(layout.ranges().items()):
        if not (math.isfinite(values[j]) and lo <= values[j] <= hi):
            _fail(f"values[{j}]", f"{name} = {float(values[j])!r} must be finite and in [{lo:g}, {hi:g}]")
        if not (math.isnan(stderr[j]) or stderr[j] >= 0):
            _fail(f"stderr[{j}]", f"{name}'s standard error {float(stderr[j])!r} must be >= 0 (or null)")
    finite = np.isfinite(cov)
    if not np.array_equal(finite, finite.T) or not np.allclose(cov[finite], cov.T[finite], rtol=1e-9, atol=0.0):
        _fail("covariance", "is not symmetric")
    var = np.diag(cov)
    known = np.isfinite(var) & np.isfinite(stderr)
    if np.any(var[np.isfinite(var)] < 0) or not np.allclose(np.sqrt(np.maximum(var[known], 0.0)), stderr[known],
                                                              rtol=1e-9, atol=0.0):
        _fail("covariance", "its diagonal is not the square of 'stderr'")
    for g in layout.groups:
        for b in PER_GROUP:
            _copy(d, ("groups", g, b), layout.index(Layout.name(b, g)), values, stderr)
    for n in layout.shared:
        _copy(d, ("shared", n), layout.index(n), values, stderr)
    return out


def _copy(d, path, j, values, stderr):
    """Check the readable entry d[path...] = {"value": , "stderr": } against the arrays."""
    entry = d
    for p in path:
        if not isinstance(entry, dict) or p not in entry:
            _fail(".".join(path), "is missing")
        entry = entry[p]
    key = ".".join(path)
    if not isinstance(entry, dict):
        _fail(key, "must be a mapping with 'value' and 'stderr'")
    _agree(key + ".value", entry.get("value"), float(values[j]))
    _agree(key + ".stderr", entry.get("stderr"), float(stderr[j]))


def written(res):
    """The fit.json mapping of a fit result `res` (`FitResult.to_dict`)."""
    pick = lambda n: {"value": res.value(n), "stderr": res.params[n].stderr}
    name = Layout.name
    out = {
        "format": FORMAT, "version": VERSION,
        "method": res.method, "objective": res.objective, "spin_law": res.spin_law, "decay": res.decay,
        "groups": {g: {b: pick(name(b, g)) for b in PER_GROUP} for g in res.groups},
        "shared": {n: pick(n) for n in res.layout.shared},
        "fixed": dict(res.fixed), "vary": [bool(v) for v in res.vary],
        "parameters": list(res.names),
        "values": res.values.tolist(), "stderr": res.stderr.tolist(),
        "covariance": res.covariance.tolist(), "correlation": res.correlation.tolist(),
        "loss": res.loss, "n_points": res.n_points, "n_params": res.n_params,
        "reduced_chi2": res.reduced_chi2, "residual_scatter": res.residual_scatter,
        "aic": res.aic, "bic": res.bic, "converged": res.converged, "identified": res.identified,
        "iterations": sum(res.iterations.values()), "iterations_by_stage": dict(res.iterations),
        "grad_norm": res.grad_norm,
        "residuals": np.asarray(res.residuals).tolist(), "predicted": np.asarray(res.predicted).tolist(),
        "predicted_stderr": np.asarray(res.predicted_stderr).tolist(),
        "warnings": list(res.warnings),
        "intervals": [{"parameter": p.name, "level": p.level, "low": p.interval.low, "high": p.interval.high,
                       "open_low": p.interval.open_low, "open_high": p.interval.open_high,
                       "threshold": p.threshold, "method": p.method} for p in res.profiles.values()],
        "excluded": [{"row": row, "reason": why} for row, why in res.excluded],
        "extra": res._extra(),
    }
    per_drop = {k: np.asarray(getattr(res.per_drop, k)) for k in ("residuals", "predicted", "predicted_stderr")}
    return packed(json_safe(out), res.data, per_drop)


def checked_data(d, digest=None):
    """The embedded data set d of a fit.json; unless it matches the SHA-256
    `digest` it was written with, passed through the checks of a CSV
    (`Dataset.from_columns`): a hand edit cannot bring a drop a CSV would refuse."""
    group, groups = d["group"], None
    if isinstance(group, dict):  # packed: labels and each drop's index into them
        labels, index = group["labels"], unpack({"int64": group["int64"]})
        group = np.asarray(labels, dtype=str)[index]
        if sorted(set(labels)) == labels:  # as `group_table` gives them (a damaged index fails the digest)
            groups = labels, index
    unpacked = {**d, "columns": {k: unpack(v) for k, v in d["columns"].items()}, "lines": unpack(d["lines"]),
                "group": group}
    data = Dataset.from_dict(unpacked)
    if digest is not None and digest == data_digest(data, groups):
        return data
    cols = {k: v for k, v in data.columns.items() if v is not None}
    if "group" in data.header:
        cols["group"] = data.group
    with warnings.catch_warnings():  # its unit warnings are the data's own, kept in it
        warnings.simplefilter("ignore")
        Dataset.from_columns(cols, name="its data")
    return data


def read_fit(kinds, d, where):
    """The fit of a fit.json mapping d, of the class kinds[d["method"]] ({method:
    class}); ValueError naming `where` (a file) for one that is not complete or not
    consistent, or of a method not in `kinds`."""
    from .._inference.objective import OBJECTIVES, layout_for

    try:
        check_header(d, FORMAT, VERSION, older=(1,))
        data = checked_data(d["data"], d.get("data_sha256"))
        if d["objective"] not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {d['objective']!r}")
        layout = layout_for(data, d["spin_law"], bool(d["decay"])).with_fixed(d["fixed"])
        if list(layout.names) != list(d["parameters"]):
            raise ValueError(f"its parameters {d['parameters']} are not those of its data and spin law "
                             f"({list(layout.names)})")
        if [bool(v) for v in layout.free] != d["vary"]:
            raise ValueError(f"its fitted parameters {d['vary']} are not those its data and fixed values give "
                             f"({[bool(v) for v in layout.free]})")
        if d["method"] not in kinds:
            raise ValueError(f"it holds a {d['method']!r} fit, not one of {sorted(kinds)}")
        kind = kinds[d["method"]]
        arr = checked_arrays(d, layout, data).__getitem__
        flat = dict(
            values=arr("values"), stderr=arr("stderr"), covariance=arr("covariance"), correlation=arr("correlation"),
            loss=_float(d["loss"]), n_points=int(d["n_points"]), n_params=int(d["n_params"]),
            reduced_chi2=_float(d["reduced_chi2"]), aic=_float(d["aic"]), bic=_float(d["bic"]),
            identified=bool(d["identified"]), converged=bool(d["converged"]),
            iterations=dict(d["iterations_by_stage"]), grad_norm=_float(d["grad_norm"]),
            residuals=arr("residuals"), predicted=arr("predicted"), predicted_stderr=arr("predicted_stderr"))
        extra = d["extra"]
        more = {} if kind.method == "joint" else {"chi": ChiPoints(
            np.asarray(extra["nu"], float), np.asarray(extra["chi"], float), np.asarray(extra["chi_group"], int))}
        res = kind(objective=d["objective"], layout=layout, data=data, **records(flat), **more,
                   warnings=tuple(d["warnings"]), excluded=tuple((e["row"], e["reason"]) for e in d["excluded"]))
        res._caches["profiles"].update(_read_intervals(d.get("intervals", []), res))
        return res
    except (ValueError, LookupError, TypeError, AttributeError, DataError) as e:
        raise ValueError(f"{where}: not a complete jaxpen fit.json ({type(e).__name__}: {e})") from None


def _read_intervals(entries, res):
    """The profiles fit.json keeps: their intervals (the curves are not kept)."""
    from .profile import Interval, Profile

    empty = np.zeros(0)
    return {(e["parameter"], float(e["level"])): Profile(
        e["parameter"], empty, empty, empty.astype(bool), _float(e["threshold"]), float(e["level"]),
        # JSON has no infinity: an open end there is null
        Interval(-math.inf if e["low"] is None else float(e["low"]),
                 math.inf if e["high"] is None else float(e["high"]), bool(e["open_low"]), bool(e["open_high"])),
        res.value(e["parameter"]), e["method"]) for e in entries}


def _float(x):
    return math.nan if x is None else float(x)
