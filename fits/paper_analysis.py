"""Reproduce the paper's analysis with the fitting library, on the shipped
(reconstructed) data set or on a CSV of your own.

Run:  python fits/paper_analysis.py [CSV] [--out fits/out] [--bootstrap 200] [--folds 5]
                                    [--no-compare] [--no-figures]

1. the joint fit of Kv, Kz0 (per group) and C to every depth, with the paper's
   stepwise fit beside it: report.txt, fit.json and the paper's Figs. 3-6 as PNG;
2. the same data fitted in the paper's framing (spinning drops as independent
   ratios delta/delta0), side by side with (1): what that framing costs;
3. parametric-bootstrap percentile intervals (--bootstrap B);
4. the model comparison of every spin law with and without spin decay
   (compare.txt, compare.json, compare_laws.png), which shows where the linear law
   fails on the DEM group of the shipped data.
For the shipped data, Kv[dem] is held at the DEM calibration (`jaxpen.EXAMPLE_FIXED`):
its single drop height determines one combination of Kv and Kz0 only.
"""

import argparse
from pathlib import Path

import jaxpen


def side_by_side(a, b):
    """Lines of a table: each parameter of two fits with its standard error."""
    lines = [f"  {'parameter':<18}{a.objective:>24}{b.objective:>24}   stderr ratio"]
    for name in a.names:
        pa, pb = a.params[name], b.params[name]
        cell = lambda p: f"{p.value:.5g} +- {p.stderr:.2g}" if p.stderr is not None else f"{p.value:.5g} (fixed)"
        ratio = f"{pb.stderr / pa.stderr:.2f}" if pa.stderr and pb.stderr else "-"
        lines.append(f"  {name:<18}{cell(pa):>24}{cell(pb):>24}   {ratio:>8}")
    return lines


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("csv", nargs="?", help="data file (default: the shipped reconstructed data set)")
    p.add_argument("--out", default="fits/out", help="output folder")
    p.add_argument("--bootstrap", type=int, default=200, metavar="B", help="bootstrap refits (0: none)")
    p.add_argument("--folds", type=int, default=5, help="cross-validation folds of the model comparison")
    p.add_argument("--no-compare", action="store_true", help="skip the model comparison")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    a = p.parse_args(argv)

    data = jaxpen.load_example() if a.csv is None else jaxpen.load_csv(a.csv)
    fix = dict(jaxpen.EXAMPLE_FIXED) if a.csv is None else {}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)

    joint = jaxpen.fit(data, fix=fix)
    stepwise = jaxpen.fit_stepwise(data, fix=fix)
    ratios = jaxpen.fit(data, fix=fix, objective="ratios", start=dict(zip(joint.names, joint.values)))
    boot = joint.bootstrap(a.bootstrap) if a.bootstrap else None
    text = "\n".join([joint.report(baseline=stepwise, bootstrap=boot), "",
                      "The same data in the paper's framing (independent ratios) beside the exact likelihood:",
                      *side_by_side(joint, ratios)])
    (out / "report.txt").write_text(text + "\n")
    joint.to_json(out / "fit.json")
    print(text)
    if not a.no_figures:
        joint.save_figures(out, baseline=stepwise)
    if not a.no_compare:
        comp = jaxpen.compare(data, fix=fix, folds=a.folds, progress=True)
        (out / "compare.txt").write_text(str(comp) + "\n")
        comp.to_json(out / "compare.json")
        if not a.no_figures:
            comp.figure().savefig(out / "compare_laws.png", dpi=200)
        print("\n" + str(comp))
    print(f"\nwrote the outputs into {out}")


if __name__ == "__main__":
    main()
