#!/usr/bin/env bash
# Per-axis gains on the world's skin (docs/world.md, issue 18): per fingertip, calibrate gains on a
# bring-up recording, a fresh collection with the client on them, calibrate fit; two rounds (the
# second with the first fit's rotations held).
# Prerequisites in $W: skin.yaml from hw check (docs/world.md, "Bring-up on the world"); truth_cal.yaml,
# the world's true calibration (written below if missing; used for the error columns only).
# Run from the repository root: W=runs/bringup bash experiments/world_gains_bringup.sh
cd "$(dirname "$0")/.."
export PYTHONPATH=$PWD
PY=${PY:-"nice -n 15 python"}
W=${W:-runs/bringup}
[ -f $W/truth_cal.yaml ] || $PY -c "from copskin.hardware.world import WorldSkin; from copskin.hardware.world_config import WorldConfig, default_world_path; WorldSkin.true_calibration(WorldConfig.load(default_world_path())).save('$W/truth_cal.yaml')"
for M in ${MODS:-index_tip ring_tip middle_tip thumb_tip}; do
  echo "=== $M"; date -u
  [ -f $W/${M}_bringup.h5 ] || $PY -m copskin calibrate collect --world emulator --module $M --samples 2400 --world-calibration $W/skin.yaml --out $W/${M}_bringup.h5 | tail -2
  $PY -m copskin calibrate gains $W/${M}_bringup.h5 --skin $W/skin.yaml --out $W/g1_$M.yaml --truth $W/truth_cal.yaml; echo "gains1 exit $?"
  $PY -m copskin calibrate collect --world emulator --module $M --samples 2400 --seed 1 --world-calibration $W/g1_$M.yaml --out $W/${M}_g1.h5 | tail -1
  $PY -m copskin calibrate fit $W/${M}_g1.h5 --truth $W/${M}_g1.truth.yaml --skin $W/skin.yaml --out $W/${M}_g1_rot.yaml > $W/${M}_g1_fit.txt 2>&1; echo "fit1 exit $?"
  grep -E "chosen|accepted|error vs truth|live taxels" $W/${M}_g1_fit.txt | tr -s ' '
  $PY -m copskin calibrate gains $W/${M}_bringup.h5 --skin $W/skin.yaml --rotations $W/${M}_g1_rot.yaml --out $W/g2_$M.yaml --truth $W/truth_cal.yaml; echo "gains2 exit $?"
  $PY -m copskin calibrate collect --world emulator --module $M --samples 2400 --seed 2 --world-calibration $W/g2_$M.yaml --out $W/${M}_g2.h5 | tail -1
  $PY -m copskin calibrate fit $W/${M}_g2.h5 --truth $W/${M}_g2.truth.yaml --skin $W/skin.yaml --out $W/${M}_g2_rot.yaml > $W/${M}_g2_fit.txt 2>&1; echo "fit2 exit $?"
  grep -E "chosen|accepted|error vs truth|live taxels" $W/${M}_g2_fit.txt | tr -s ' '
done
date -u
