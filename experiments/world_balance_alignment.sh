#!/usr/bin/env bash
# Part 2 of the emulator-world experiment (docs/results.md, "Through the emulator"):
# (a) the bring-up on the world: `copskin hw check` against the world's idle skin writes skin.yaml
#     (offsets, z sign, dead taxels; gains nominal), then the evaluation with that file;
# (b) the aligned CoP observation for cop: refined estimator + the sensing surface's normal.
# TRIALS per ball (default 3; the paper's protocol: TRIALS=10).
set -euo pipefail
TRIALS=${TRIALS:-3}
PY=${PY:-python}
W=copskin/hardware/data
OUT=${OUT:-runs/world}
mkdir -p $OUT
$PY -m copskin emulate --world $W/real.yaml --source idle --port 5917 --duration 20 & EMU=$!
sleep 5
$PY -m copskin hw check --xela ws://127.0.0.1:5917 --no-press --seconds 3 --out $OUT/skin.yaml || true   # exit 1: dead taxels found
wait $EMU
for r in cop taxel bin; do
  $PY -m copskin eval policies/balance/$r --world emulator --trials $TRIALS --world-calibration $OUT/skin.yaml \
      --cop-method paper --cop-normal estimate
done
A="--cop-method refined --cop-normal surface"
$PY -m copskin eval policies/balance/cop --world emulator --trials $TRIALS $A
$PY -m copskin eval policies/balance/cop --world emulator --trials $TRIALS $A --world-calibration nominal
$PY -m copskin eval policies/balance/cop --world emulator --trials $TRIALS $A --world-calibration $OUT/skin.yaml
$PY -m copskin eval policies/balance/cop --world emulator --trials $TRIALS $A --world-config $W/ideal.yaml
# (c) which part of real.yaml the aligned cop loses to
$PY -m copskin eval policies/balance/cop --world emulator --trials $TRIALS $A --world-config experiments/worlds/real_mapping.yaml
$PY -m copskin eval policies/balance/cop --world emulator --trials $TRIALS $A --world-config experiments/worlds/real_quiet.yaml
# the other representations through the deploy default (refined + surface since 17 Dec)
for r in vec mag pos base; do
  $PY -m copskin eval policies/balance/$r --world emulator --trials $TRIALS
done
