#!/usr/bin/env bash
# The bring-up's calibrations through an evaluation (docs/world.md, "The bring-up's calibrations
# through an evaluation"; issue 18). On the emulated real world (real.yaml):
# (1) bring-up: `hw check` against the world's idle skin writes skin.yaml (offsets, dead taxels;
#     gains and rotations nominal); per observed fingertip `calibrate collect --world emulator`
#     with the client on skin.yaml, `calibrate fit` (exit 3: rejected, nominal rotations kept;
#     a module with a dead taxel — middle_tip, thumb_tip on this world — cannot be fitted:
#     `calibrate fit` refuses its recording, exit 2, naming the taxel); `calibrate apply` puts
#     the accepted fits' rotations into skin_fit.yaml (none accepted: skin.yaml itself);
# (2) diagnostics of what rotations alone would buy: the same collect and fit with the client on
#     the world's true gains and drift (`--world-calibration truth`), applied to skin.yaml
#     (skin_fit_truegains.yaml); the world's true rotations of the four fingertips applied to
#     skin.yaml (skin_truerot.yaml; experiments/world_true_rotations.py writes what collect
#     writes as .truth.yaml, for the thumb too, whose collect fails at its default pose, exit 2);
#     and the world's true calibration with the nominal rotations (truth_nominalrot.yaml: the
#     truth's offsets, gains, drift and dead taxels alone);
# (3) the evaluations, paired (same trials, seeds and world; only --world-calibration differs):
#     nominal, skin.yaml, skin_fit.yaml, skin_fit_truegains.yaml, skin_truerot.yaml,
#     truth_nominalrot.yaml, truth; for
#     the insertion policies of INSERTION (GROUPS_INS, TRIALS_INS per shape) and the balance
#     policies of BALANCE (TRIALS_BAL per ball); CALS picks calibrations (default all seven);
# (4) the paired tables: experiments/summarize_world_calibration.py.
# Writes the calibration files to WORK and the JSON/markdown to OUT/{insertion,balance}/<rep>/.
set -euo pipefail
PY=${PY:-python}
OUT=${OUT:-experiments/results/world/calibration}
WORK=${WORK:-runs/world_calibration}
TRIALS_INS=${TRIALS_INS:-10}
TRIALS_BAL=${TRIALS_BAL:-3}
INSERTION=${INSERTION:-"cop taxel"}
BALANCE=${BALANCE:-"cop"}
GROUPS_INS=${GROUPS_INS:-"nominal"}
TIPS="index_tip middle_tip ring_tip thumb_tip"
PORT=${PORT:-5931}
W=copskin/hardware/data
mkdir -p $WORK/bringup $WORK/truegains
# (1) hw check
$PY -m copskin emulate --world $W/real.yaml --source idle --port $PORT --duration 20 & EMU=$!
sleep 6
$PY -m copskin hw check --xela ws://127.0.0.1:$PORT --no-press --seconds 3 --out $WORK/skin.yaml || true  # exit 1: 7 dead taxels
wait $EMU
# (1, 2) per fingertip: collect + fit through the bring-up's client and the true one
for tag in bringup truegains; do
  cal=$WORK/skin.yaml; [ $tag = truegains ] && cal=truth
  for m in $TIPS; do
    $PY -m copskin calibrate collect --world emulator --module $m --samples 2400 --world-calibration $cal \
        --out $WORK/$tag/$m.h5 || echo "calibrate collect $tag $m: exit $? (thumb_tip: the default pose does not work)"
    $PY -m copskin calibrate fit $WORK/$tag/$m.h5 --truth $WORK/$tag/$m.truth.yaml --out $WORK/$tag/${m}_rot.yaml \
        || echo "calibrate fit $tag $m: exit $? (3: rejected, nominal rotations kept; 2: refused, e.g. a dead taxel)"
  done
done
accepted() { for f in "$@"; do [ -f $f ] && grep -q '^status: accepted' $f && echo $f; done; true; }
for tag in bringup truegains; do
  name=skin_fit; [ $tag = truegains ] && name=skin_fit_truegains
  ok=$(accepted $WORK/$tag/*_rot.yaml)
  if [ -n "$ok" ]; then
    $PY -m copskin calibrate apply $WORK/skin.yaml $ok --out $WORK/$name.yaml
  else  # no fit accepted: the nominal rotations stay
    cp $WORK/skin.yaml $WORK/$name.yaml
  fi
done
$PY experiments/world_true_rotations.py $WORK/truerot --gains-only $WORK/truth_nominalrot.yaml  # + the truth without its rotations
$PY -m copskin calibrate apply $WORK/skin.yaml $WORK/truerot/*.truth.yaml --out $WORK/skin_truerot.yaml
# (3) the evaluations
CALS=${CALS:-"nominal $WORK/skin.yaml $WORK/skin_fit.yaml $WORK/skin_fit_truegains.yaml $WORK/skin_truerot.yaml $WORK/truth_nominalrot.yaml truth"}
G=(); for g in $GROUPS_INS; do G+=(--group $g); done
for r in $INSERTION; do
  for c in $CALS; do
    $PY -m copskin eval policies/insertion/$r --world emulator --trials $TRIALS_INS "${G[@]}" --world-calibration $c \
        --out $OUT/insertion/$r
  done
done
for r in $BALANCE; do
  for c in $CALS; do
    $PY -m copskin eval policies/balance/$r --world emulator --trials $TRIALS_BAL --world-calibration $c \
        --out $OUT/balance/$r
  done
done
# (4) the tables (rows whose file is missing are skipped)
S=refined_surface
for task in insertion balance; do
  reps=$INSERTION; [ $task = balance ] && reps=$BALANCE
  for r in $reps; do
    D=$OUT/$task/$r
    rows=()
    for lc in nominal=_nominal hw-check=_skin hw-check+fit=_skin_fit hw-check+fit-true-gains=_skin_fit_truegains \
              hw-check+true-rotations=_skin_truerot truth-without-rotations=_truth_nominalrot truth=; do
      f=$D/world_real${lc#*=}_$S.json
      if [ -f $f ]; then rows+=("${lc%%=*}=$f"); fi
    done
    echo "## $task $r"
    $PY experiments/summarize_world_calibration.py "${rows[@]}"
  done
done
