#!/usr/bin/env bash
# Shipped insertion policies through the emulated world (docs/world.md, "Insertion"): the
# protocol's nominal condition, TRIALS per shape (default 10, the paper's), the deploy default
# estimator (refined + surface). REPS: the representations. Per representation, three runs:
# real.yaml (the gap), ideal.yaml (no gap: the deploy path alone) and real.yaml with the oracle
# contact observation (the actuator, joint and command-delay gap alone).
# Writes experiments/results/world/insertion/<rep>/world_{real,ideal}_refined_surface[_oracle].{json,md}.
set -euo pipefail
TRIALS=${TRIALS:-10}
REPS=${REPS:-"cop vec bin base"}
PY=${PY:-python}
OUT=${OUT:-experiments/results/world/insertion}
W=copskin/hardware/data
for r in $REPS; do
  d=policies/insertion/$r
  $PY -m copskin eval $d --world emulator --trials $TRIALS --out $OUT/$r                               # real world
  $PY -m copskin eval $d --world emulator --trials $TRIALS --out $OUT/$r --world-config $W/ideal.yaml  # no gap
  $PY -m copskin eval $d --world emulator --trials $TRIALS --out $OUT/$r --observation oracle          # the hand's gap alone
done
