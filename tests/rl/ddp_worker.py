"""One rank of tests/rl/test_multiprocess.py (run under torchrun): trains the balance task for
two PPO iterations on the CPU through copskin.rl.runner.train, then gathers every rank's actor
parameters and ball masses and writes, on rank 0, whether the parameters agree (they must:
rsl-rl reduces the gradients) and whether the ranks' environments differ (seed + RANK)."""

import json
import sys

import torch
import torch.distributed as dist

import copskin.rl.runner as runner_mod
from copskin.rl.config import preset

out, backend = sys.argv[1], sys.argv[2]
seen = {}
real_build = runner_mod.build_runner


def build(cfg, env, log_dir, device):
    seen["runner"] = r = real_build(cfg, env, log_dir, device)
    seen["init"] = torch.cat([p.detach().flatten().clone() for p in r.alg.actor.parameters()])
    seen["mass"] = torch.as_tensor(env.backend.field("body_mass")[:, env.ball_id].copy())
    return r


runner_mod.build_runner = build
over = {"warp_device": "cpu"} if backend == "warp" else {}
cfg = preset("cpu", task="balance", num_envs=4, iterations=2, num_steps_per_env=4, save_interval=1, backend=backend,
             task_overrides=over)
res = runner_mod.train(cfg, out=out, console=False)
params = torch.cat([p.detach().flatten() for p in seen["runner"].alg.actor.parameters()])
world = dist.get_world_size()
gathered = [torch.zeros_like(params) for _ in range(world)]
dist.all_gather(gathered, params)
masses = [torch.zeros_like(seen["mass"]) for _ in range(world)]
dist.all_gather(masses, seen["mass"])
if dist.get_rank() == 0:
    with open(f"{out}/ddp.json", "w") as fh:
        json.dump({"world": world, "params_equal": all(torch.equal(g, gathered[0]) for g in gathered),
                   "params_moved": float((gathered[0] - seen["init"]).abs().max()),
                   "masses": [m.tolist() for m in masses], "env_steps": res["env_steps"],
                   "backend": type(seen["runner"].env.backend).__name__}, fh)
