#!/usr/bin/env bash
# Shipped insertion policies through the emulated world (docs/world.md, "Insertion"): TRIALS per
# shape (default 10, the paper's), the deploy default estimator (refined + surface). REPS: the
# representations. Per representation, three runs: real.yaml (the gap; the protocol's nominal,
# OOD-init and masked groups), and on the nominal group only ideal.yaml (no gap: the deploy path
# alone) and real.yaml with the oracle contact observation (the actuator, joint and
# command-delay gap alone).
# Writes experiments/results/world/insertion/<rep>/world_{real,ideal}_refined_surface[_oracle].{json,md}.
# POLICIES: the policies' folder (default policies/insertion); SET="key=value ...": task overrides
# (--set), e.g. the plain-hole policies shipped until the lead-in (restored from git: `git archive
# 4aca33a policies/insertion | tar -x -C DIR`): POLICIES=DIR/policies/insertion SET=lead_in=0
# OUT=experiments/results/world/insertion-plain-hole.
set -euo pipefail
TRIALS=${TRIALS:-10}
REPS=${REPS:-"cop vec bin base"}
PY=${PY:-python}
OUT=${OUT:-experiments/results/world/insertion}
POLICIES=${POLICIES:-policies/insertion}
EXTRA=(); for kv in ${SET:-}; do EXTRA+=(--set "$kv"); done
W=copskin/hardware/data
for r in $REPS; do
  d=$POLICIES/$r
  X=(--world emulator --trials $TRIALS --out $OUT/$r ${EXTRA[@]+"${EXTRA[@]}"})
  $PY -m copskin eval $d "${X[@]}"                               # real world
  $PY -m copskin eval $d "${X[@]}" --world-config $W/ideal.yaml --group nominal  # no gap
  $PY -m copskin eval $d "${X[@]}" --observation oracle --group nominal          # the hand's gap alone
done
