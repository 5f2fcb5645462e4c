#!/usr/bin/env bash
# Shipped balance policies through the emulated world (docs/world.md, docs/results.md).
# TRIALS per ball (default 3; the paper's protocol is 10: TRIALS=10), REPS the representations.
# Every run writes policies/balance/<rep>/eval/world_<name>[_<calibration>][_<cop>][_<observation>].{json,md}
# next to the simulator's results.json (never over it).
set -euo pipefail
TRIALS=${TRIALS:-3}
REPS=${REPS:-"cop taxel bin"}
PY=${PY:-python}
W=copskin/hardware/data
P="--cop-method paper --cop-normal estimate"   # the paper's estimator (the deploy default before 17 Dec)
for r in $REPS; do
  d=policies/balance/$r
  $PY -m copskin eval $d --world emulator --trials $TRIALS $P                                   # real world, calibrated skin
  $PY -m copskin eval $d --world emulator --trials $TRIALS $P --world-calibration nominal      # real world, no calibration file
  $PY -m copskin eval $d --world emulator --trials $TRIALS $P --world-config $W/ideal.yaml     # no gap: the taxels -> CoP path alone
  $PY -m copskin eval $d --world emulator --trials $TRIALS $P --world-config $W/ideal.yaml --observation oracle
  $PY -m copskin eval $d --world emulator --trials $TRIALS $P --observation oracle             # real actuators and joints, the simulator's contact
done
