"""Benchmark: fit.json and the CSV at 10^6 drops: fit.json's size, the time to load
it and predict, and jaxpen.load_csv against numpy's own CSV reader.

Run:  python benchmarks/bench_fitjson.py [--n 1000000]

The fit of the shipped data set is given a data set of n drops (the shipped drops'
conditions repeated, with their predictions; each drop's depth, sigma and
residual moved by its own 1 % noise, as measured ones would be): a result of the
size a 10^6-drop fit of data in a few conditions writes, without its long fit.
Prints the file's size against the CSV's, FitResult.from_json and a one-drop
FitResult.predict from the loaded file (warm: compiled on the fit first), and the
same for the file in list form (its packed arrays written out as JSON lists, as
fit.json holds them below the packing size), with the target (under a second) as
PASS/MISS. Then the data as a CSV (the numeric columns and the group), read by
jaxpen.load_csv and by numpy.loadtxt (the numeric columns only, as floats: no
checks, no text kept), target within 2x.
"""

import argparse
import base64
import dataclasses
import json
import os
import tempfile
import time

import numpy as np

import jaxpen

DROP = {"d": 0.02, "rho": 7800.0, "rho_g": 2500.0, "phi": 0.6, "h": 0.1, "omega": 5.0, "group": "experiment"}


def large(res, n, seed=0):
    """res with its data's conditions (and per-drop predictions) repeated to n drops,
    each drop's depth, sigma and residual moved by 1 % noise of its own."""
    idx = np.arange(n) % res.data.n
    noise = np.exp(0.01 * np.random.default_rng(seed).standard_normal(n))
    cols = {k: v[idx] * (noise if k in ("delta", "sigma") else 1) for k, v in res.data.columns.items()
            if v is not None}
    data = jaxpen.Dataset.from_columns({**cols, "group": res.data.group[idx]}, name=f"{n} drops")
    per_drop = {k: np.asarray(getattr(res, k))[idx] for k in ("residuals", "predicted", "predicted_stderr")}
    per_drop["residuals"] = per_drop["residuals"] * noise
    return dataclasses.replace(res, data=data, per_drop=jaxpen.model.PerDrop(**per_drop))


def as_lists(x):
    """fit.json's mapping x with its packed arrays ({"float64": base64}, {"int64": ...},
    a table and its index {"float64", "uint8"}, the group's {"labels", "int64"})
    written out as JSON lists (NaN as null)."""
    if isinstance(x, dict):
        kinds = {"float64": "<f8", "int64": "<i8", "uint8": "u1"}
        if set(x) == {"float64", "uint8"}:
            table, index = (np.frombuffer(base64.b64decode(x[k]), dtype=kinds[k]) for k in ("float64", "uint8"))
            return [None if v != v else v for v in table[index].tolist()]
        if (kind := next(iter(x), None)) in kinds and len(x) == 1:
            a = np.frombuffer(base64.b64decode(x[kind]), dtype=kinds[kind])
            return [None if v != v else v for v in a.tolist()]
        if set(x) == {"labels", "int64"}:
            return np.asarray(x["labels"])[as_lists({"int64": x["int64"]})].tolist()
        return {k: as_lists(v) for k, v in x.items()}
    return [as_lists(v) for v in x] if isinstance(x, list) else x


def timed(fn, repeats=3):
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1_000_000)
    a = ap.parse_args()
    res = jaxpen.fit(jaxpen.load_example(), fix=jaxpen.EXAMPLE_FIXED)
    expected = float(res.predict(DROP).depth)
    big = large(res, a.n)
    folder = tempfile.mkdtemp()
    rows = []
    def write_lists(path):
        with open(path, "w") as f:
            json.dump(as_lists(big.to_dict()), f)

    writers = {"packed": big.to_json, "lists": write_lists}
    for form, write in writers.items():
        path = os.path.join(folder, f"fit_{form}.json")
        t_write, _ = timed(lambda path=path, write=write: write(path), repeats=1)
        t_load, back = timed(lambda path=path: jaxpen.FitResult.from_json(path))
        t_pred, pred = timed(lambda back=back: back.predict(DROP))
        assert float(pred.depth) == expected, "the loaded fit predicts another depth"
        rows.append((form, os.path.getsize(path), t_write, t_load, t_pred))
    numeric = ("d", "rho", "rho_g", "phi", "h", "omega", "delta")
    csv = os.path.join(folder, "data.csv")
    with open(csv, "w") as f:
        f.write(",".join(numeric + ("group",)) + "\n")
        cols = [big.data.columns[k].tolist() for k in numeric] + [big.data.group.tolist()]
        f.writelines(",".join(map(str, row)) + "\n" for row in zip(*cols))
    csv_mb = os.path.getsize(csv) / 1e6
    print(f"fit.json of {a.n} drops (their CSV: {csv_mb:.0f} MB)")
    print(f"{'form':8} {'size MB':>8} {'x CSV':>6} {'write s':>8} {'load s':>7} {'predict s':>9}")
    for form, size, tw, tl, tp in rows:
        print(f"{form:8} {size / 1e6:8.1f} {size / 1e6 / csv_mb:6.2f} {tw:8.2f} {tl:7.3f} {tp:9.3f}")
    packed = rows[0]
    load_predict = packed[3] + packed[4]
    print(f"\nload + predict one drop, packed: {load_predict:.3f} s (target < 1 s: "
          f"{'PASS' if load_predict < 1.0 else 'MISS'}); {rows[1][3] / packed[3]:.1f}x faster to load than lists")
    t_np, ref = timed(lambda: np.loadtxt(csv, delimiter=",", skiprows=1, usecols=range(len(numeric))))
    t_jp, ds = timed(lambda: jaxpen.load_csv(csv))
    assert np.array_equal(np.column_stack([ds.columns[k] for k in numeric]), ref), "load_csv read other numbers"
    print(f"CSV of {a.n} rows: jaxpen.load_csv {t_jp:.2f} s, numpy.loadtxt {t_np:.2f} s: {t_jp / t_np:.2f}x "
          f"(target <= 2x: {'PASS' if t_jp <= 2 * t_np else 'MISS'})")

if __name__ == "__main__":
    main()
