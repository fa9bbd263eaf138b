"""Time to answer: every row of the time-to-answer table in one run.

Run:  pip install -e '.[bench]' && python benchmarks/bench_time.py [--repeats 3] [--pytest]
          [--large-n 1000,10000,100000] [--only cli,pytest,batch,devices,ode,fit,large-n]

Rows (wall time of whole commands in fresh processes, the median of --repeats):
  jaxpen fit --out DIR (shipped data, figures): cold (a fresh HOME and an empty
      JAXPEN_CACHE each time: nothing cached anywhere, matplotlib's font cache
      included) and warm (the HOME and cache a cold run filled);
  against benchmarks/scipy_fit_script.py, the same fit (solve_ivp with an event
      inside least_squares) and one figure, run cold (a fresh HOME) and warm (that
      HOME again) beside each jaxpen run: jaxpen / scipy cold and warm, and the
      script's values against those of the cold run's fit.json;
  where a cold jaxpen fit spends its time (imports, tracing, lowering, XLA
      compiles, figures, the rest), from JAX's compile log;
  jaxpen compare: cold (--compare-repeats, default 1: it takes minutes);
  jaxpen predict (one drop), jaxpen design, jaxpen plan: warm;
  python -m pytest (with --pytest);
  a new batch size in a warm process: the extra time of the first call of each
      size (100 ... 10^6 drops) over a second call of the same size;
  batched ODE, 10,000 random drops: jaxpen (method "ode"), the numba DOPRI5 loop of
      benchmarks/numba_dopri5.py with 1 and 2 threads and a scipy solve_ivp loop,
      each at the loosest tolerance that is at least as accurate as jaxpen
      (max relative error against the Lambert-W depth); jaxpen also on two forced
      host devices;
  joint fit after compiling against scipy least_squares over solve_ivp
      (benchmarks/bench_fit.py --skip-cli);
  jaxpen.fit at --large-n drops (one bed, the saturating law, data simulated at
      LARGE_TRUTH with 1.5 % lognormal noise and a sigma column), a fresh process
      per n: the second call's seconds, seconds per drop against the smallest n's,
      and the process's peak RSS.
--only runs some sections (the summary shows their rows); the JSON holds what ran
and is written only with --out. Targets: those of the table in the rows printed
(jaxpen fit <= 1.0x the scipy script cold and <= 0.4x warm; the batched ODE >= 2x
faster than numba on both cores and >= 200x the scipy loop; pytest <= 120 s; the
100k fit's time per drop <= 3x the 1k fit's, peak RSS <= 4 GB; and the absolute
targets of the command lines).
"""

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
EXE = shutil.which("jaxpen", path=os.path.dirname(sys.executable)) or shutil.which("jaxpen")
PREDICT = ["predict", "--d", "0.02", "--rho", "14920", "--rho-g", "2500", "--phi", "0.6", "--h", "0.1",
           "--omega", "5", "--Kv", "0.39", "--Kz0", "7.2", "--C", "0.08"]
DESIGN = ["design", "--target-depth", "0.04", "--d", "0.025", "--rho", "8160", "--rho-g", "2500", "--phi", "0.6",
          "--omega", "10", "--Kv", "0.39", "--Kz0", "7.2", "--C", "0.08"]
PLAN = ["plan", "--n", "20", "--values", "Kv=0.39,Kz0=7.2,C=0.08", "--noise", "0.02", "--sphere", "0.02,14920",
        "--sphere", "0.08,1150", "--bed", "2500,0.6", "--h-range", "0.002,0.412", "--omega-range", "0,10"]


SCIPY_SCRIPT = HERE / "scipy_fit_script.py"
# what would point matplotlib (or anything else) at caches outside HOME
HOME_OVERRIDES = ("MPLCONFIGDIR", "XDG_CACHE_HOME", "XDG_CONFIG_HOME", "XDG_DATA_HOME")


def wall(cmd, env=None, cwd=None, stderr=False):
    """(seconds, stdout) of cmd in a fresh process (and its stderr with stderr=True);
    env: variables to set, None values to remove."""
    full = dict(os.environ)
    for k, v in (env or {}).items():
        if v is None:
            full.pop(k, None)
        else:
            full[k] = v
    t = time.perf_counter()
    p = subprocess.run(cmd, env=full, cwd=cwd, capture_output=True, text=True)
    el = time.perf_counter() - t
    if p.returncode != 0:
        raise RuntimeError(f"{cmd} exited {p.returncode}:\n{p.stderr[-2000:]}")
    return (el, p.stdout, p.stderr) if stderr else (el, p.stdout)


def home_env(home):
    """A HOME of its own (made empty if new) with JAXPEN_CACHE in it: a run under a
    new one finds nothing cached anywhere (XLA and export caches, matplotlib's)."""
    home.mkdir(parents=True, exist_ok=True)
    return {"HOME": str(home), "JAXPEN_CACHE": str(home / ".cache" / "jaxpen"), **dict.fromkeys(HOME_OVERRIDES)}


def scipy_values(text):
    """{name: value} of the "name = value" lines scipy_fit_script.py prints."""
    return {m.group(1): float(m.group(2)) for m in re.finditer(r"^(\S+\[\S+\]|C) = (\S+)", text, re.M)}


def cli_rows(tmp, repeats, compare_repeats):
    """Wall times of the command lines; each repeat runs the scipy script and jaxpen
    fit cold (each in a fresh HOME of its own), then both warm, interleaved so that
    a load on the machine falls on both alike."""
    rows = {k: [] for k in ("fit cold", "fit warm", "scipy script cold", "scipy script warm")}
    agree = []
    for i in range(repeats):
        jenv, senv = home_env(tmp / f"home{i}"), home_env(tmp / f"scipyhome{i}")
        el, out = wall([sys.executable, str(SCIPY_SCRIPT), "--out", str(tmp / f"scipy_cold{i}")], senv)
        rows["scipy script cold"].append(el)
        rows["fit cold"].append(wall([EXE, "fit", "--out", str(tmp / f"cold{i}")], jenv)[0])
        rows["scipy script warm"].append(wall([sys.executable, str(SCIPY_SCRIPT), "--out",
                                               str(tmp / f"scipy_warm{i}")], senv)[0])
        rows["fit warm"].append(wall([EXE, "fit", "--out", str(tmp / f"warm{i}")], jenv)[0])
        fj = json.loads((tmp / f"cold{i}" / "fit.json").read_text())
        sv = scipy_values(out)
        agree.append(max(abs(sv[n] / v - 1) for n, v in zip(fj["parameters"], fj["values"])))
    rows["compare cold"] = [wall([EXE, "compare", "--out", str(tmp / f"cmp{i}")],
                                 home_env(tmp / f"cmphome{i}"))[0] for i in range(compare_repeats)]
    for name, args in (("predict warm", PREDICT), ("design warm", DESIGN), ("plan warm", PLAN)):
        env = home_env(tmp / "home0")
        wall([EXE, *args] + (["--out", str(tmp / "plan")] if name.startswith("plan") else []), env)  # fill
        rows[name] = [wall([EXE, *args] + (["--out", str(tmp / "plan")] if name.startswith("plan") else []),
                           env)[0] for _ in range(repeats)]
    return rows, {"max_rel_diff": agree, "scipy": sv, "jaxpen": dict(zip(fj["parameters"], fj["values"]))}


# what JAX logs (JAX_LOG_COMPILES=1) at the end of each stage of a new program
STAGES = {"trace": r"Finished tracing \S+ for \S+ in ([\d.e+-]+) sec",
          "lower": r"Finished jaxpr to MLIR module conversion \S+ in ([\d.e+-]+) sec",
          "XLA compile": r"Finished XLA compilation of \S+ in ([\d.e+-]+) sec"}


def cold_breakdown(tmp, repeats):
    """Where a cold `jaxpen fit` spends its time, each part the median of `repeats`
    pairs of fresh-HOME runs, one with --no-figures: the interpreter and the
    imports (`python -c "import jaxpen"` against `python -c pass`), JAX's tracing,
    lowering and XLA compiles of the run without figures (summed from its log of
    every program), the rest of that run (running the kernels, statistics, report,
    export-cache writes), and what the figures add (the run with them against the
    one without: matplotlib's import and font cache, the model curves' programs,
    the drawing)."""
    parts = {k: [] for k in ("total", "interpreter", "imports", *STAGES, "programs", "figures")}
    for i in range(repeats):
        env = {**home_env(tmp / f"bd{i}"), "JAX_LOG_COMPILES": "1"}
        el, _, log = wall([EXE, "fit", "--no-figures", "--out", str(tmp / f"bd{i}" / "out")], env, stderr=True)
        for k, pat in STAGES.items():
            parts[k].append(sum(float(x) for x in re.findall(pat, log)))
        parts["programs"].append(len(re.findall(STAGES["XLA compile"], log)))
        total = wall([EXE, "fit", "--out", str(tmp / f"bdf{i}")], home_env(tmp / f"bdf{i}"))[0]
        parts["total"].append(total)
        parts["figures"].append(total - el)
        bare = wall([sys.executable, "-c", "pass"], home_env(tmp / f"bi{i}"))[0]
        parts["interpreter"].append(bare)
        parts["imports"].append(wall([sys.executable, "-c", "import jaxpen"], home_env(tmp / f"bi{i}"))[0] - bare)
    med = {k: statistics.median(v) for k, v in parts.items()}
    med["rest"] = med["total"] - sum(med[k] for k in ("interpreter", "imports", *STAGES, "figures"))
    return med


BATCH_SCRIPT = r"""
import json, sys, time
import numpy as np, jaxpen
rng = np.random.default_rng(0)
def call(n, h=None):
    h = rng.uniform(0.01, 1.0, n) if h is None else h
    t = time.perf_counter()
    jaxpen.penetration_depth(0.02, 8000.0, 2500.0, 0.6, h, 5.0, Kv=0.39, Kz0=7.2, C=0.08).block_until_ready()
    return time.perf_counter() - t
first = {n: call(n) for n in (10, 1000)}  # the two compiled sizes, first calls
out = {}
for n in (100, 37, 10_000, 12_345, 100_000, 1_000_000):
    h = rng.uniform(0.01, 1.0, n)  # the same drops twice: the difference is what a new size costs
    a, b = call(n, h), call(n, h)
    out[n] = {"first": a, "second": b, "overhead": a - b}
print(json.dumps({"compile_calls": first, "sizes": out}))
"""

DEVICE_SCRIPT = r"""
import json, time
import numpy as np, jaxpen, jax
rng = np.random.default_rng(0)
h = rng.uniform(0.002, 2.0, 10_000)
f = lambda: jaxpen.penetration_depth(0.03, 7710.0, 2500.0, 0.6, h, 5.0, Kv=0.39, Kz0=7.2, C=0.08).block_until_ready()
f()
ts = []
for _ in range(3):
    t = time.perf_counter(); f(); ts.append(time.perf_counter() - t)
print(json.dumps({"devices": jax.device_count(), "us_per_drop": min(ts) / h.size * 1e6}))
"""


LARGE_TRUTH = {"Kv": 0.45, "Kz0": 9.0, "C": 0.07, "chi_max": 0.75}
LARGE_SCRIPT = r"""
import json, resource, sys, time
import numpy as np, jaxpen
n, truth = int(sys.argv[1]), json.loads(sys.argv[2])
rng = np.random.default_rng(0)
spheres = np.array([(0.02, 14920.0), (0.025, 8160.0), (0.03, 7710.0), (0.08, 1150.0)])  # the paper's, d and rho
s = spheres[rng.integers(len(spheres), size=n)]
cols = {"group": ["bed"] * n, "d": s[:, 0], "rho": s[:, 1], "rho_g": np.full(n, 2500.0), "phi": np.full(n, 0.6),
        "h": np.exp(rng.uniform(np.log(0.002), np.log(0.4), n)), "omega": rng.uniform(0.0, 20.0, n)}
spin = {k: v for k, v in truth.items() if k not in ("Kv", "Kz0")}
true = np.asarray(jaxpen.penetration_depth(cols["d"], cols["rho"], cols["rho_g"], cols["phi"], cols["h"],
                                           cols["omega"], Kv=truth["Kv"], Kz0=truth["Kz0"],
                                           spin_law="saturating", **spin))
cols["delta"] = true * np.exp(0.015 * rng.standard_normal(n))
cols["sigma"] = 0.015 * cols["delta"]
t = time.perf_counter()
data = jaxpen.Dataset.from_columns(cols)
t_data = time.perf_counter() - t
ts = []
for _ in range(2):
    t = time.perf_counter()
    f = jaxpen.fit(data, spin_law="saturating")
    ts.append(time.perf_counter() - t)
names = {"Kv": "Kv[bed]", "Kz0": "Kz0[bed]"}
print(json.dumps({"n": n, "first_s": ts[0], "second_s": ts[1], "dataset_s": t_data, "converged": bool(f.converged),
                  "iterations": f.iterations, "values": dict(zip(f.names, map(float, f.values))),
                  "max_rel_err": max(abs(f.value(names.get(k, k)) / v - 1) for k, v in truth.items()),
                  "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}, default=str))
"""


def large_n_rows(sizes):
    """jaxpen.fit at each n in a fresh process: {n: its JSON line}."""
    out = {}
    for n in sizes:
        print(f"  n = {n} ...", flush=True)
        out[n] = json.loads(wall([sys.executable, "-c", LARGE_SCRIPT, str(n), json.dumps(LARGE_TRUTH)])[1]
                            .strip().splitlines()[-1])
    ref = out[min(out)]
    for r in out.values():
        r["s_per_drop"] = r["second_s"] / r["n"]
        r["per_drop_ratio"] = r["s_per_drop"] / (ref["second_s"] / ref["n"])
    return out


def batch_rows():
    _, out = wall([sys.executable, "-c", BATCH_SCRIPT])
    return json.loads(out.strip().splitlines()[-1])


def device_rows():
    res = {}
    for k in (1, 2):
        env = {"XLA_FLAGS": f"--xla_force_host_platform_device_count={k}"}
        res[k] = json.loads(wall([sys.executable, "-c", DEVICE_SCRIPT], env)[1].strip().splitlines()[-1])
    return res


def ode_rows(n=10_000, n_scipy=300):
    import bench_predict as bp
    import jax
    import jax.numpy as jnp
    import numba
    import numba_dopri5

    import jaxpen

    x, s = bp.draw_drops(n, 0)
    u0, kv, kz = 2 * s["ht"], np.full(n, bp.KV), s["Kz"]
    ref = np.asarray(jaxpen.model.exact_depth_tilde(jnp.asarray(u0), bp.KV, jnp.asarray(kz)))
    depth, compile_s, t_jax = bp.time_jax(x, "ode")
    err_jax = bp.rel_err(depth / s["L"], ref)[1]
    steps = jax.jit(jax.vmap(lambda u, k: jaxpen.model.ode_steps_tilde(u, bp.KV, k)[0]))(u0, kz)
    out = {"jaxpen": {"s": t_jax, "max_err": err_jax, "compile_s": compile_s, "steps": float(np.mean(steps))}}
    numba_dopri5.warmup()
    for tol in (1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13, 1e-14):  # loosest at least as accurate as jaxpen
        d, n_steps = numba_dopri5.depth_tilde(u0, kv, kz, tol, tol, steps=True)
        err = bp.rel_err(d, ref)[1]
        if err <= err_jax:
            break
    for threads in (1, 2):
        numba.set_num_threads(threads)
        ts = []
        for _ in range(3):
            t = time.perf_counter()
            numba_dopri5.depth_tilde(u0, kv, kz, tol, tol)
            ts.append(time.perf_counter() - t)
        out[f"numba {threads} thread(s)"] = {"s": min(ts), "max_err": err, "tol": tol,
                                             "steps": float(np.mean(n_steps)), "matched": bool(err <= err_jax)}
    sub = np.random.default_rng(1).choice(n, n_scipy, replace=False)
    err_sub = bp.rel_err(depth[sub] / s["L"][sub], ref[sub])[1]
    for meth, rtol, atol in bp.SCIPY_LADDER:
        t = time.perf_counter()
        dz = bp.scipy_depth_tilde(s["ht"][sub], s["Kz"][sub], meth, rtol, atol)
        el = time.perf_counter() - t
        e = bp.rel_err(dz, ref[sub])[1]
        if e <= err_sub:
            break
    out["scipy"] = {"s": el / n_scipy * n, "max_err": e, "rtol": rtol, "subset": n_scipy, "matched": bool(e <= err_sub)}
    return out


def fit_row():
    _, text = wall([sys.executable, str(HERE / "bench_fit.py"), "--skip-cli"])
    m = re.search(r"ratio scipy / jaxpen fit after compiling: ([\d.,]+)x", text)
    warm = re.search(r"fit after compiling:\s+([\d.]+) s", text)
    scipy = re.search(r"== scipy least_squares.*?\ntime ([\d.]+) s", text, re.S)
    return {"ratio": float(m.group(1).replace(",", "")), "jaxpen_s": float(warm.group(1)),
            "scipy_s": float(scipy.group(1))}


SECTIONS = ("cli", "pytest", "batch", "devices", "ode", "fit", "large-n")
GB = 1e9


def summary(res):
    """(name, value, target, met) per row of what ran; met None where there is no target."""
    rows = []
    if "cli" in res:
        med = {k: statistics.median(v) for k, v in res["cli"].items() if v}
        r_cold = med["fit cold"] / med["scipy script cold"]
        r_warm = med["fit warm"] / med["scipy script warm"]
        agree = max(res["scipy_agreement"]["max_rel_diff"])
        rows += [
            ("jaxpen fit, fresh HOME and cache", f"{med['fit cold']:.1f} s", "<= 12 s", med["fit cold"] <= 12),
            ("jaxpen fit, warm", f"{med['fit warm']:.1f} s", "<= 4 s", med["fit warm"] <= 4),
            ("scipy script (fit + 1 figure), fresh HOME", f"{med['scipy script cold']:.1f} s", "", None),
            ("scipy script, warm", f"{med['scipy script warm']:.1f} s", "", None),
            ("  jaxpen fit cold / scipy script cold", f"{r_cold:.2f}x", "<= 1.0x", r_cold <= 1.0),
            ("  jaxpen fit warm / scipy script warm", f"{r_warm:.2f}x", "<= 0.4x", r_warm <= 0.4),
            ("  scipy script values vs jaxpen fit", f"{agree:.1e} rel", "<= 1e-4", agree <= 1e-4),
        ]
        bd = res.get("cold_breakdown")
        if bd:
            rows.append(("  cold fit: " + ", ".join(f"{k} {bd[k]:.1f}" for k in (
                "interpreter", "imports", *STAGES, "figures", "rest")) + f" s; {bd['programs']:.0f} programs",
                "", "", None))
        if "compare cold" in med:
            rows.append(("jaxpen compare, empty cache", f"{med['compare cold']:.1f} s", "<= 30 s",
                         med["compare cold"] <= 30))
        rows += [
            ("jaxpen predict one drop, warm", f"{med['predict warm']:.1f} s", "<= 2.5 s", med["predict warm"] <= 2.5),
            ("jaxpen design, warm", f"{med['design warm']:.1f} s", "<= 2.5 s", med["design warm"] <= 2.5),
            ("jaxpen plan, warm (no target)", f"{med['plan warm']:.1f} s", "", None),
        ]
    if "pytest" in res:
        rows.append(("python -m pytest", f"{res['pytest']:.0f} s", "<= 120 s", res["pytest"] <= 120))
    if "batch" in res:
        overhead = max(v["overhead"] for v in res["batch"]["sizes"].values())
        rows.append(("new batch size, worst overhead", f"{overhead:.3f} s", "<= 0.2 s, no compile", overhead <= 0.2))
    if "ode" in res:
        ode = res["ode"]
        j, nb = ode["jaxpen"], ode["numba 2 thread(s)"]
        t_j, t_n2 = j["s"], nb["s"]
        same = "same accuracy" if nb["matched"] else "NOT matched: its tightest tolerance"
        rows += [
            ("batched ODE 10k: jaxpen", f"{t_j / 1e4 * 1e6:.1f} us/drop (err {j['max_err']:.1e}), "
             f"{j['steps']:.1f} steps/drop, {t_j / 1e4 / j['steps'] * 1e9:.0f} ns/step", "", None),
            (f"  numba 2 threads, {same}",
             f"{t_n2 / 1e4 * 1e6:.1f} us/drop (tol {nb['tol']:.0e}, err {nb['max_err']:.1e}), "
             f"{nb['steps']:.1f} steps/drop, {t_n2 / 1e4 / nb['steps'] * 1e9:.0f} ns/step", "", None),
            ("  numba 2 threads / jaxpen", f"{t_n2 / t_j:.2f}x", ">= 2x", nb["matched"] and t_n2 / t_j >= 2),
            ("  numba 1 thread", f"{ode['numba 1 thread(s)']['s'] / 1e4 * 1e6:.1f} us/drop", "", None),
            ("  scipy loop / jaxpen",
             f"{ode['scipy']['s'] / t_j:.0f}x" + ("" if ode["scipy"]["matched"] else " (NOT matched)"),
             ">= 200x", ode["scipy"]["matched"] and ode["scipy"]["s"] / t_j >= 200),
        ]
    if "devices" in res:
        rows.append(("  jaxpen on 1 / 2 host devices", f"{res['devices'][1]['us_per_drop']:.1f} / "
                     f"{res['devices'][2]['us_per_drop']:.1f} us/drop", "", None))
    if "fit" in res:
        rows.append(("joint fit after compiling: scipy / jaxpen", f"{res['fit']['ratio']:.1f}x "
                     f"({res['fit']['scipy_s']:.2f} s / {res['fit']['jaxpen_s']:.3f} s)", ">= 50x",
                     res["fit"]["ratio"] >= 50))
    if "large_n" in res:
        big = res["large_n"]
        n0, n1 = min(big), max(big)
        for n, r in big.items():
            rows.append((f"jaxpen.fit saturating, n = {n:,}, 2nd call",
                         f"{r['second_s']:.2f} s, {r['s_per_drop'] * 1e6:.1f} us/drop", "", None))
            if n > n0:  # the target is the largest n's (100k) against the smallest's (1k)
                rows.append((f"  per drop vs n = {n0:,}", f"{r['per_drop_ratio']:.2f}x", "<= 3x" if n == n1 else "",
                             r["per_drop_ratio"] <= 3 if n == n1 else None))
            rows.append(("  peak RSS", f"{r['peak_rss_bytes'] / GB:.2f} GB", "<= 4 GB", r["peak_rss_bytes"] <= 4 * GB))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--compare-repeats", type=int, default=1)
    ap.add_argument("--pytest", action="store_true", help="also time `python -m pytest` (several minutes)")
    ap.add_argument("--large-n", default="1000,10000,100000", help="drop counts of the large-n fit rows")
    ap.add_argument("--only", help=f"comma list of sections to run, of {', '.join(SECTIONS)} (default: all; "
                                   "pytest only with --pytest or named here); the JSON is then written only to --out")
    ap.add_argument("--out", help="JSON file (default: benchmarks/results/bench_time.json for a full run)")
    a = ap.parse_args()
    only = SECTIONS if a.only is None else tuple(x.strip() for x in a.only.split(","))
    bad = [x for x in only if x not in SECTIONS]
    if bad:
        ap.error(f"--only: unknown section(s) {bad}; choose of {SECTIONS}")
    run = set(only) - ({"pytest"} if a.only is None and not a.pytest else set())
    sizes = sorted({int(float(x)) for x in a.large_n.split(",")})
    out = a.out or (str(HERE / "results" / "bench_time.json") if a.only is None else None)
    if EXE is None:
        sys.exit("no `jaxpen` command found (pip install -e .)")
    if "ode" in run:
        try:
            import numba  # noqa: F401  (checked first: the sections before it take many minutes)
        except ImportError:
            sys.exit("the ode section needs numba: pip install -e '.[bench]'")
    res = {}
    partial = Path(out or Path(tempfile.gettempdir()) / "bench_time.json").with_suffix(".partial.json")

    def keep():  # what ran so far, should a later section fail
        partial.parent.mkdir(parents=True, exist_ok=True)
        partial.write_text(json.dumps(res, default=str))

    t0 = time.perf_counter()
    if "cli" in run:
        with tempfile.TemporaryDirectory() as tmp:
            print("command line (and the scipy script) ...", flush=True)
            res["cli"], res["scipy_agreement"] = cli_rows(Path(tmp), a.repeats, a.compare_repeats)
            print("where a cold jaxpen fit spends its time ...", flush=True)
            res["cold_breakdown"] = cold_breakdown(Path(tmp), a.repeats)
        keep()
    if "pytest" in run:
        print("pytest ...", flush=True)
        res["pytest"] = wall([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"], cwd=HERE.parent)[0]
        keep()
    steps = (("batch", "batch", "batch sizes", batch_rows), ("devices", "devices", "devices", device_rows),
             ("ode", "ode", "batched ODE", ode_rows), ("fit", "fit", "fit", fit_row),
             ("large-n", "large_n", "large-n fits", lambda: large_n_rows(sizes)))
    for section, key, label, rows_of in steps:
        if section in run:
            print(f"{label} ...", flush=True)
            res[key] = rows_of()
            keep()
    res["wall_s"] = time.perf_counter() - t0

    rows = summary(res)
    res["rows"] = [{"row": name, "value": val, "target": target, "met": ok} for name, val, target, ok in rows]
    if "cli" in res:
        print(f"\n== time to answer (median of {a.repeats}; cli runs: "
              + ", ".join(f"{k} {', '.join(f'{x:.1f}' for x in v)}" for k, v in res["cli"].items() if v) + ") ==")
    else:
        print("\n== time to answer ==")
    for name, val, target, ok in rows:
        verdict = "" if ok is None else ("met" if ok else "MISSED")
        print(f"  {name:42s} {val:>34s}  {target:22s} {verdict}")
    print(f"(whole run {res['wall_s']:.0f} s)")
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(res, indent=1, default=str))
        print(f"wrote {out}")
    partial.unlink(missing_ok=True)


if __name__ == "__main__":
    main()
