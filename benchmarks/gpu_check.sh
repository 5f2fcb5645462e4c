#!/usr/bin/env bash
# One GPU session's checks of the MuJoCo Warp backend (docs/gpu.md), sized for one 10-minute
# call on one H100-class GPU. Run from the repository root in an environment with copskin's
# extras, MuJoCo Warp and a CUDA build of torch:
#
#     bash benchmarks/gpu_check.sh [OUT_DIR]          # OUT_DIR default: gpu_check_out
#
# COPSKIN_GPU_CHECK_DEVICE=cpu runs the same steps on Warp's CPU device with tiny sizes (to try
# the script on a machine without a GPU; the CUDA-only test is skipped there).
#
# The insertion steps (insertion-parity, train-insertion) make the limits sum past 10 minutes:
# if the first call runs out, run them alone in a second call:
#     GPU_CHECK_ONLY="env insertion-parity train-insertion" bash benchmarks/gpu_check.sh OUT_DIR
#
# Each step prints a header and its own time; a failing step does not stop the later ones
# (the script exits non-zero at the end if any failed). The Warp kernel cache goes to
# OUT_DIR/warp-cache: the first CUDA compile of MuJoCo Warp's kernels takes minutes; carry that
# folder to a later session to skip it.
set -uo pipefail
OUT="${1:-gpu_check_out}"
mkdir -p "$OUT"
export WARP_CACHE_PATH="${WARP_CACHE_PATH:-$(cd "$OUT" && pwd)/warp-cache}"
PY="${PYTHON:-python}"
DEV="${COPSKIN_GPU_CHECK_DEVICE:-cuda}"
if [ "$DEV" = cpu ]; then
  BENCH=(--device cpu --envs 4 --steps 2 --repeats 1 --nthread 1); TRAIN=(--num-envs 4 --iterations 1 --set warp_device=cpu)
  TRAIN_INS=(--num-envs 4 --iterations 1 --set warp_device=cpu)
else
  BENCH=(--envs 1024 4096 16384 --steps 20 --repeats 3 --cpu-max-envs 4096); TRAIN=(--num-envs 4096 --iterations 2)
  TRAIN_INS=(--num-envs 4096 --iterations 1)
fi
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
failed=()

ONLY="${GPU_CHECK_ONLY:-}"  # e.g. GPU_CHECK_ONLY="env insertion-parity train-insertion": those steps only
step() {  # step NAME TIMEOUT_S COMMAND...
  local name="$1" limit="$2"; shift 2
  if [ -n "$ONLY" ] && [[ " $ONLY " != *" $name "* ]]; then echo "=== $name: skipped (GPU_CHECK_ONLY)"; return; fi
  echo "=== $name (limit ${limit}s)"
  local t0=$SECONDS
  if timeout "$limit" "$@" > >(tee "$OUT/$name.log") 2>&1; then
    echo "=== $name: ok in $((SECONDS - t0)) s"
  else
    echo "=== $name: FAILED (rc $?) after $((SECONDS - t0)) s"; failed+=("$name")
  fi
}

step env 30 bash -c "nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv || true; $PY - <<'EOF'
import torch, mujoco, warp as wp, mujoco_warp as mjw
wp.init()
print('torch', torch.__version__, 'cuda', torch.cuda.is_available(), torch.version.cuda)
print('mujoco', mujoco.__version__, 'mujoco_warp', mjw.__version__, 'warp', wp.__version__, 'cuda devices', wp.get_cuda_device_count())
EOF"
# 1. correctness on CUDA: parity with mujoco.batch, zero-copy, masked reset, subset step,
#    divergence, derived constants, CUDA graph == eager loop, the balance task on warp
step parity 200 env COPSKIN_TEST_WARP_DEVICE="$DEV" "$PY" -m pytest -q -p no:cacheprovider \
  tests/sim/test_warp_backend.py tests/tasks/test_warp_task.py tests/rl/test_backend_choice.py
# 1b. insertion on warp: parked shapes, contact pairs, held-peg parity, the scripted descent
#     into the holes (slow test included; its scene compiles its own kernels on first use)
step insertion-parity 300 env COPSKIN_TEST_WARP_DEVICE="$DEV" "$PY" -m pytest -q -p no:cacheprovider \
  tests/tasks/test_warp_insertion.py
# 2. throughput: warp vs the CPU backend on this machine's cores (CPU rows capped at 4096 worlds)
step bench 220 "$PY" benchmarks/gpu_step.py "${BENCH[@]}"
# 3. the training path end to end: gpu preset (warp when CUDA is seen), 2 PPO iterations
step train 100 "$PY" -m copskin train --task balance --obs cop --preset gpu --device "$DEV" --backend warp \
  "${TRAIN[@]}" --out "$OUT/runs"
# 4. insertion's training path: one PPO iteration on warp (4096 worlds: do the contact
#    capacities, warp_nconmax 128 / warp_njmax 256 per world, hold? overflows show as diverged worlds)
step train-insertion 200 "$PY" -m copskin train --task insertion --obs cop --preset gpu --device "$DEV" \
  --backend warp "${TRAIN_INS[@]}" --out "$OUT/runs"
if [ ${#failed[@]} -ne 0 ]; then echo "failed: ${failed[*]}"; exit 1; fi
echo "all gpu checks passed"
