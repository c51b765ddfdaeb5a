#!/usr/bin/env bash
# The `--json` line of every command that has one, each written to OUT/NAME.json: run it with the
# binary before and after a change of the CLI's output code and `diff -r` the two directories.
# Usage: scripts/json_lines.sh [BIN] [OUT] (default target/release/mmnarx, target/json_lines).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${1:-target/release/mmnarx}")
out=${2:-target/json_lines}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$out"
tanks=tests/data/cascaded_tanks
fit=(fit --data "$tanks/train.csv" --y y --u u --n 1..2 --p 0..1 --intercept --least-squares)

# NAME ARGS…: the last stdout line of `mmnarx ARGS…`, the scratch directory's path and the
# measured seconds made neutral
line() {
    local name=$1
    shift
    "$bin" "$@" </dev/null | tail -n 1 | sed -E "s#$work#WORK#g; s#\"seconds\":[0-9.e-]+#\"seconds\":T#g" >"$out/$name.json"
}

line generate generate tanks --out "$work/gen" --seed 3 --json
line fit_single "${fit[@]}" --out "$work/single.json" --json
line fit_greedy "${fit[@]}" --search greedy --out "$work/greedy.json" --json
line fit_multi "${fit[@]}" --schedule y --zones 6 --buffer 0.5 --out "$work/multi.json" --json
line fit_auto fit --data "$tanks/train.csv" --y y --u u --auto --n 1..2 --p 0..1 --nk 1 \
    --out "$work/auto.json" --json
line fit_output_error "${fit[@]}" --output-error --out "$work/oe.json" --json
line fit_multi_cv "${fit[@]}" --schedule u --zones 4 --cv 3 --out "$work/cv.json" --json
line fit_multi_oe "${fit[@]}" --schedule y --zones 6 --buffer 0.5 --output-error --cv 3 \
    --out "$work/multi_oe.json" --json
line simulate simulate --model "$work/multi.json" --data "$tanks/test.csv" --skip 5 --json
line simulate_two simulate --model "$work/single.json" --data "$tanks/test.csv" \
    --data "$tanks/train.csv" --skip 5 --json
line compare compare --model "$work/single.json" --data "$tanks/test.csv" --skip 5 --json
line compare_two compare --model "$work/single.json" --data "$tanks/test.csv" \
    --data "$tanks/train.csv" --skip 5 --json
line compare_report compare --model "$work/single.json" --data "$tanks/test.csv" --skip 5 \
    --out "$work/report.html" --json
# the loop against the built-in tanks on their own identification data
gen=(--data "$work/gen/train.csv" --y level --u u --n 1..2 --p 0..1 --nk 1 --intercept)
"$bin" fit "${gen[@]}" --invertible --out "$work/plant.json" >/dev/null
"$bin" fit "${gen[@]}" --invertible --schedule level --zones auto:2 --out "$work/plant_multi.json" >/dev/null
bounds=(--u-min 0 --u-max 10)
line tune tune --model "$work/plant.json" --data "$work/gen/test.csv" "${bounds[@]}" --runs 2 \
    --run-length 300 --out "$work/tuning.json" --json
head -n 301 "$work/gen/reference.csv" >"$work/ref.csv"
plant=(--plant-cmd "$bin plant tanks" --reference "$work/ref.csv" "${bounds[@]}")
line control control --model "$work/plant.json" --tuning "$work/tuning.json" "${plant[@]}" --json
line control_multi control --model "$work/plant_multi.json" "${plant[@]}" --json
line control_pi control --model "$work/plant.json" --controller pi "${plant[@]}" --json
line control_pi_fixed control --controller pi --pi 0.5,0.05 "${plant[@]}" --json
