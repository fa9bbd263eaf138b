#!/usr/bin/env bash
# What the command line prints on the shipped data, for comparing two trees.
#
# usage: benchmarks/outputs.sh SRC OUT
#   SRC: a jaxpen tree (this clone, or `git worktree add /tmp/base REV` of another
#   revision); OUT: a folder for the outputs (emptied). Runs fit (with a bootstrap),
#   fit with the saturating law and spin decay, compare, predict (one drop and a
#   CSV), design (height and spin) and plan (from values and from the fit) with SRC's
#   jaxpen and the python on PATH, and a short posterior (sample), each command's output in OUT/NAME.txt. Compare two
#   runs with `diff -r`, ignoring the "Time:" lines and the paths.
set -u
SRC=$(cd "$1" && pwd); OUT=$2
rm -rf "$OUT"; mkdir -p "$OUT"; OUT=$(cd "$OUT" && pwd)
export JAXPEN_CACHE="$OUT/cache"
run() {
  name=$1; shift
  (cd "$OUT" && python -P -c "import sys; sys.path.insert(0, '$SRC'); from jaxpen._cli.main import run; run()" "$@" \
    > "$OUT/$name.txt" 2>&1; echo "rc=$?" >> "$OUT/$name.txt")
}
SPHERE=(--d 0.025 --rho 8160 --rho-g 2500 --phi 0.6)
run fit fit --out fitout --bootstrap 20
run fit_dec fit --out fitdec --decay --spin-law saturating --no-figures
run compare compare --out cmp --folds 2
run predict1 predict --d 0.02 --rho 14920 --rho-g 2500 --phi 0.6 --h 0.1 --omega 5 --Kv 0.39 --Kz0 7.2 --C 0.08
run predictcsv predict "$SRC/data/spinning_sphere_reconstructed.csv" --params fitout/fit.json --out pred.csv
run design1 design --target-depth 0.04 "${SPHERE[@]}" --omega 10 --Kv 0.39 --Kz0 7.2 --C 0.08
run design2 design --target-depth 0.06 "${SPHERE[@]}" --h 0.1 --params fitout/fit.json --group experiment
run plan1 plan --n 35 --values Kv=0.39,Kz0=7.2,C=0.08 --noise 0.02 --criterion C --sphere 0.02,14920 \
  --sphere 0.03,7710 --sphere 0.08,1150 --bed 2500,0.6 --h-range 0.002,0.412 --omega-range 0,10 --out plan1 --no-figures
run plan2 plan --n 10 --params fitout/fit.json --group experiment --sphere 0.08,1150 --h-range 0.002,2 \
  --omega-range 0,10 --out plan2 --no-figures
run sample sample --out post --draws 200 --warmup 200 --chains 2 --no-figures
rm -rf "$OUT/cache"
