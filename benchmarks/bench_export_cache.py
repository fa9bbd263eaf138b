"""Does the export cache pay? `jaxpen` commands with the export cache and JAX's
persistent compilation cache (what the command line does), against JAX's cache alone
(JAXPEN_EXPORT_CACHE=0), run alternately.

Run:  python benchmarks/bench_export_cache.py [-n 3] [--commands fit,predict,design]

Per command and arm: cold (an empty cache folder every run) and warm (the folder a
first, untimed run filled), the median wall time of -n runs of the `jaxpen` command
in fresh processes, and the ratio of the arms. The commands: `fit --out DIR
--no-figures` (the shipped data; figures are the same in both arms), `predict` of
one drop under that fit's fit.json, and `design` of a height for a depth.
"""

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ARMS = {"export + XLA cache": "1", "XLA cache only": "0"}
DROP = ["--d", "0.025", "--rho", "8160", "--rho-g", "2500", "--phi", "0.6", "--group", "experiment"]


def commands(fit_json):
    return {
        "fit": ["fit", "--out", "OUT", "--no-figures"],
        "predict": ["predict", "--params", str(fit_json), *DROP, "--h", "0.1", "--omega", "5"],
        "design": ["design", "--params", str(fit_json), *DROP, "--target-depth", "0.03", "--omega", "5"],
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("-n", type=int, default=3, help="timed runs per arm, cold and warm")
    ap.add_argument("--commands", default="fit,predict,design")
    a = ap.parse_args()
    exe = shutil.which("jaxpen", path=str(Path(sys.executable).parent)) or shutil.which("jaxpen")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        fit_json = tmp / "params" / "fit.json"
        subprocess.run([exe, "fit", "--out", str(fit_json.parent), "--no-figures", "--no-intervals"], check=True,
                       capture_output=True, env=dict(os.environ, JAXPEN_CACHE=str(tmp / "params-cache")))
        runs = 0

        def run(command, cache, export):
            nonlocal runs
            runs += 1
            argv = [str(tmp / f"out{runs}") if c == "OUT" else c for c in command]
            env = dict(os.environ, JAXPEN_CACHE=str(cache), JAXPEN_EXPORT_CACHE=export)
            t = time.perf_counter()
            p = subprocess.run([exe, *argv], env=env, capture_output=True, text=True)
            if p.returncode != 0:
                sys.exit(f"jaxpen {' '.join(argv)} exited {p.returncode}:\n{p.stderr[-2000:]}")
            return time.perf_counter() - t

        print(f"{'command':8} {'arm':20} {'cold s':>8} {'warm s':>8}")
        for name in a.commands.split(","):
            command = commands(fit_json)[name]
            times = {arm: {"cold": [], "warm": []} for arm in ARMS}
            for export in ARMS.values():
                run(command, tmp / f"warm-{name}-{export}", export)  # fills the warm arm's cache
            for i in range(a.n):
                for arm, export in ARMS.items():
                    times[arm]["cold"].append(run(command, tmp / f"cold-{name}-{export}-{i}", export))
                    times[arm]["warm"].append(run(command, tmp / f"warm-{name}-{export}", export))
            med = {arm: {k: statistics.median(v) for k, v in t.items()} for arm, t in times.items()}
            for arm in ARMS:
                print(f"{name:8} {arm:20} {med[arm]['cold']:8.2f} {med[arm]['warm']:8.2f}")
            with_export, alone = (med[arm] for arm in ARMS)
            print(f"{name:8} {'export / XLA alone':20} {with_export['cold'] / alone['cold']:7.2f}x "
                  f"{with_export['warm'] / alone['warm']:7.2f}x")


if __name__ == "__main__":
    main()
