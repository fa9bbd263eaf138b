"""Reproduce the paper's analysis on the shipped (reconstructed) data set.

Run:  python fits/paper_analysis.py [--out fits/out] [--bootstrap 200]

1. the joint fit of Kv, Kz0 (per group) and C with the paper's stepwise fit beside
   it (report.txt, fit.json, predictions.csv and the paper's Figs. 3-6 as PNG);
2. the same with `--bootstrap B` percentile intervals;
3. the model comparison of every spin law with and without spin decay
   (compare.txt, compare.json, compare_laws.png), which shows where the linear
   law fails on the DEM group.
It is the command line, run with the shipped data set's defaults.
"""

import argparse
import sys

from jaxpen._cli import main

if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="fits/out")
    p.add_argument("--bootstrap", type=int, default=200)
    a = p.parse_args()
    rc = main(["fit", "--out", a.out, "--bootstrap", str(a.bootstrap)])
    rc = rc or main(["compare", "--out", a.out])
    sys.exit(rc)
