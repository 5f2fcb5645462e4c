"""Multi-process training under torchrun on the CPU (gloo): two ranks, each with its own
environments and physics backend, train two PPO iterations; rsl-rl's reductions keep the actors
identical while the environments differ. Slow (two processes, ≈ 20 s each)."""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

WORKER = Path(__file__).with_name("ddp_worker.py")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["batch", "warp"])
def test_two_cpu_ranks_stay_in_sync(tmp_path, backend):
    if backend == "warp":
        pytest.importorskip("mujoco_warp", reason="MuJoCo Warp not installed: pip install 'copskin[warp]'")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]), OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port",
           str(_free_port()), str(WORKER), str(tmp_path), backend]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    r = json.loads((tmp_path / "ddp.json").read_text())
    assert r["world"] == 2 and r["params_equal"] and r["params_moved"] > 0
    assert r["masses"][0] != r["masses"][1]            # seed + RANK: different episodes per rank
    assert r["env_steps"] == 2 * 4 * 4 * 2             # iterations × steps × envs × ranks
    assert r["backend"] == ("HostMirror" if backend == "warp" else "BatchBackend")
    assert sorted(p.name for p in (tmp_path / "balance").glob("*/model_*.pt")) == ["model_0.pt", "model_1.pt"]
