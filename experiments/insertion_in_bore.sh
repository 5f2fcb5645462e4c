#!/usr/bin/env bash
# Re-evaluate insertion runs under the in-bore goal test (docs/results.md, "The goal test"):
# the checkpoint each run's eval/results.json was made from, the same protocol (10 trials per
# shape, nominal / OOD init / 40 % masked / round trip, 30 s cap) with `--set goal_in_bore=true`
# (success needs the head's full-width section inside the straight bore, not only its bottom
# within 3 mm of the floor). Results go to OUT/insertion/<run>/eval/results.json, the layout
# experiments/summarize_insertion.py reads:
#
#   experiments/insertion_in_bore.sh RUNS OUT [RUN_GLOB]    e.g. RUNS = OUT0/5 of the recipe
#   python experiments/summarize_insertion.py OUT
#
# Resumes: a run whose result exists is skipped.
set -euo pipefail
RUNS=${1:?RUNS}; OUT=${2:?OUT}; GLOB=${3:-*}
PY=${PY:-python}
for f in "$RUNS"/insertion/$GLOB/eval/results.json; do
  [ -e "$f" ] || continue
  dir=$(dirname "$(dirname "$f")"); run=$(basename "$dir")
  dest="$OUT/insertion/$run/eval/results.json"
  [ -e "$dest" ] && continue
  ck=$($PY -c "import json, sys; print(json.load(open(sys.argv[1]))['checkpoint'])" "$f")
  tmp="$OUT/.tmp"
  $PY -m copskin eval "$dir" --trials 10 --checkpoint "$dir/$(basename "$ck")" --set goal_in_bore=true --out "$tmp"
  mkdir -p "$(dirname "$dest")"
  mv "$tmp/insertion/$run/results.json" "$dest"
  echo "in-bore: $run ($(basename "$ck"))"
done
