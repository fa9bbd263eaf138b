"""A/B timing of one `jaxpen` command on two source trees, run alternately.

This machine's speed varies by up to 2x within a day, so a number measured in
another hour is no baseline. This script runs the command from a git revision
(`--base`, checked out into a temporary worktree) and from the working tree, in
turns, each with its own cache, and prints the medians and their ratio:

    python benchmarks/bench_ab.py --base 553059f -n 4 -- fit --out OUT
    python benchmarks/bench_ab.py --base HEAD~3 --cold -n 2 -- compare --out OUT

OUT in the command is replaced by a fresh folder per run. Warm (the default): one
untimed run of each tree fills its cache first. `--cold`: an empty cache for every
run. Each tree runs as `python -m jaxpen` with PYTHONPATH set to the tree, so that
the tree's own jaxpen (and its command line) is imported.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", required=True, help="git revision to compare the working tree with")
    ap.add_argument("-n", type=int, default=3, help="timed runs of each tree")
    ap.add_argument("--cold", action="store_true", help="an empty cache for every run")
    ap.add_argument("command", nargs=argparse.REMAINDER, help="the jaxpen command, after --")
    a = ap.parse_args()
    command = [c for c in a.command if c != "--"]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base = tmp / "base"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(base), a.base],
                       check=True, capture_output=True)
        try:
            trees = {"base": base, "work": REPO}
            times = {name: [] for name in trees}

            def run(name, i):
                cache = tmp / f"cache-{name}" / (str(i) if a.cold else "")
                out = tmp / f"out-{name}-{i}"
                env = dict(os.environ, PYTHONPATH=str(trees[name]), JAXPEN_CACHE=str(cache))
                t = time.perf_counter()
                p = subprocess.run([sys.executable, "-m", "jaxpen", *[str(out) if c == "OUT" else c for c in command]],
                                   env=env, capture_output=True, text=True)
                if p.returncode != 0:
                    sys.exit(f"{name}: {command} exited {p.returncode}:\n{p.stderr[-2000:]}")
                return time.perf_counter() - t

            if not a.cold:
                for name in trees:
                    run(name, "fill")
            for i in range(a.n):
                for name in trees:
                    times[name].append(run(name, i))
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(base)], capture_output=True)
    med = {name: statistics.median(v) for name, v in times.items()}
    for name, v in times.items():
        print(f"{name:5s} median {med[name]:6.2f} s  ({', '.join(f'{x:.2f}' for x in v)})")
    print(f"work / base: {med['work'] / med['base']:.2f}x  ({'cold' if a.cold else 'warm'}, "
          f"jaxpen {' '.join(command)}, base {a.base})")


if __name__ == "__main__":
    main()
