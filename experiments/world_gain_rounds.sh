#!/usr/bin/env bash
# Rounds of calibrate gains (the previous fit's rotations held) and calibrate fit on ONE recording
# (--rescaled), then a fresh collection with the client on the last round's gains (docs/world.md).
# Needs $W/${M}_bringup.h5 (experiments/world_gains_bringup.sh collects it).
# Prerequisites in $W: skin.yaml from hw check (docs/world.md, "Bring-up on the world"); truth_cal.yaml,
# the world's true calibration (written below if missing; used for the error columns only).
# Run from the repository root: W=runs/bringup bash experiments/world_gain_rounds.sh
cd "$(dirname "$0")/.."
export PYTHONPATH=$PWD
PY=${PY:-"nice -n 15 python"}
W=${W:-runs/bringup}
[ -f $W/truth_cal.yaml ] || $PY -c "from copskin.hardware.world import WorldSkin; from copskin.hardware.world_config import WorldConfig, default_world_path; WorldSkin.true_calibration(WorldConfig.load(default_world_path())).save('$W/truth_cal.yaml')"
M=${M:-index_tip}
R=${ROUNDS:-4}
T=$W/${M}_bringup.truth.yaml
date -u
rot=""
for k in $(seq 1 $R); do
  echo "=== round $k"
  $PY -m copskin calibrate gains $W/${M}_bringup.h5 --skin $W/skin.yaml $rot --out $W/r${k}_$M.yaml --rescaled $W/${M}_r$k.h5 --truth $W/truth_cal.yaml | grep -E "fitted RMS|held-out" -A1 | tr -s ' '
  $PY -m copskin calibrate fit $W/${M}_r$k.h5 --truth $T --skin $W/skin.yaml --out $W/${M}_r${k}_rot.yaml > $W/${M}_r${k}_fit.txt 2>&1; echo "fit exit $?"
  grep -E "chosen|error vs truth, fitted" $W/${M}_r${k}_fit.txt | tr -s ' '
  rot="--rotations $W/${M}_r${k}_rot.yaml"
  date -u
done
echo "=== held out: fresh presses (seed 3), the client on round $R's gains"
$PY -m copskin calibrate collect --world emulator --module $M --samples 2400 --seed 3 --world-calibration $W/r${R}_$M.yaml --out $W/${M}_final.h5 | tail -1
$PY -m copskin calibrate fit $W/${M}_final.h5 --truth $W/${M}_final.truth.yaml --skin $W/skin.yaml --out $W/${M}_final_rot.yaml > $W/${M}_final_fit.txt 2>&1; echo "fit exit $?"
grep -E "chosen|error vs truth, fitted" $W/${M}_final_fit.txt | tr -s ' '
date -u
