"""A trained policy as TorchScript and ONNX, checked, with its sidecar (:func:`export_run`;
``copskin export RUN``, :mod:`copskin.cli.export`).

Written to ``<run>/export/`` (or ``out``), through a temporary directory renamed into place:

- ``policy.pt`` — TorchScript (rsl-rl's ``as_jit``): ``actions = policy(obs[1, D])``; a GRU
  policy keeps its batch-1 hidden state in the buffer ``hidden_state [L, 1, H]``, and
  ``policy.reset()`` zeroes it at an episode start;
- ``policy.onnx`` (+ ``policy.onnx.data`` when the exporter splits the weights) — rsl-rl's
  ``as_onnx``: inputs ``obs [1, D]`` (and ``h_in [L, 1, H]`` for a GRU), outputs ``actions``
  (and ``h_out``), stateless;
- ``policy.yaml`` — the sidecar ``deploy`` requires: observation layout (names of the ``D``
  inputs, oldest stacked step first), observed modules, representation, normal-only flag,
  history length, control rate, action pipeline (scale, EMA α, joint order and limits,
  nominal PD gains), network, files;
- ``parity.json`` — the check: the observations of a recorded rollout (the run's task, one
  environment, the deterministic in-process policy) are fed to both exports; the largest
  absolute differences of actions and hidden states against the in-process policy must be
  ≤ ``tol`` (1e-5), or the export fails (nothing is moved into place).
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
import torch

from copskin.robot.hand_data import JOINT_NAMES

from .history import HistoryWrapper
from .runner import base_env, load_policy

__all__ = ["export_run", "record_observations", "check_parity", "sidecar", "replace_dir"]


def record_observations(env, policy, steps: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``(obs (T, D), starts (T,) bool)``: the actor inputs of a ``steps``-step rollout of env 0
    with ``policy``; ``starts[t]`` marks the first step of an episode."""
    obs_l, starts = [], []
    policy.reset()
    obs = env.get_observations()
    start = True
    with torch.inference_mode():
        for _ in range(steps):
            obs_l.append(obs["actor"][:1].clone())
            starts.append(start)
            a = policy(obs)
            obs, _, dones, _ = env.step(a)
            policy.reset(dones)
            start = bool(dones[0])
    return torch.cat(obs_l), torch.tensor(starts)


def check_parity(policy, jit_path: Path, onnx_path: Path, obs: torch.Tensor, starts: torch.Tensor) -> dict:
    """Run the in-process ``policy``, the TorchScript and the ONNX export on ``obs (T, D)``
    step by step (hidden states reset where ``starts``); return the max abs differences."""
    import onnxruntime as ort
    from tensordict import TensorDict

    jit = torch.jit.load(str(jit_path))
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    names = [i.name for i in sess.get_inputs()]
    recurrent = bool(getattr(policy, "is_recurrent", False))
    h = None
    diff = {"jit_actions": 0.0, "onnx_actions": 0.0, "jit_hidden": 0.0, "onnx_hidden": 0.0}
    policy.reset()
    with torch.inference_mode():
        for t in range(obs.shape[0]):
            o = obs[t:t + 1]
            if bool(starts[t]):
                policy.reset()
                jit.reset()
                if recurrent:
                    rnn = policy.rnn.rnn
                    h = np.zeros((rnn.num_layers, 1, rnn.hidden_size), dtype=np.float32)
            a_ref = policy(TensorDict({"actor": o}, batch_size=[1]))
            a_jit = jit(o)
            feed = {names[0]: o.numpy()}
            if recurrent:
                feed[names[1]] = h
            outs = sess.run(None, feed)
            diff["jit_actions"] = max(diff["jit_actions"], float((a_jit - a_ref).abs().max()))
            diff["onnx_actions"] = max(diff["onnx_actions"], float(np.abs(outs[0] - a_ref.numpy()).max()))
            if recurrent:
                h_ref = policy.get_hidden_state()
                diff["jit_hidden"] = max(diff["jit_hidden"], float((jit.hidden_state - h_ref).abs().max()))
                diff["onnx_hidden"] = max(diff["onnx_hidden"], float(np.abs(outs[1] - h_ref.numpy()).max()))
                h = outs[1]
    diff["steps"] = int(obs.shape[0])
    diff["episodes"] = int(starts.sum())
    return diff


def sidecar(cfg, env) -> dict:
    """The deployment sidecar of a run (module docstring)."""
    task = base_env(env)
    tc = task.cfg
    names = task.obs_pipe.actor_layout()
    if isinstance(env, HistoryWrapper):
        names = env.layout(names)
    return {
        "task": cfg.task, "representation": cfg.obs, "arch": cfg.arch, "history": int(cfg.history),
        "observation": {"dim": len(names), "layout": names, "modules": list(tc.observation.modules),
                        "normal_only": bool(tc.observation.normal_only),
                        "joint_delay_s": float(tc.observation.joint_delay),
                        "contact_delay_s": [float(x) for x in tc.observation.contact_delay],
                        # the taxel path of training (mask / round trip) and its estimator: deploy
                        # estimates the CoP the same way by default (copskin.hardware.policy)
                        "round_trip": bool(tc.observation.round_trip), "taxel_mask": float(tc.observation.taxel_mask),
                        "cop_method": tc.observation.cop_method, "cop_normal": tc.observation.cop_normal},
        "control": {"rate_hz": 1.0 / task.control_dt, "dt_s": task.control_dt, "timestep_s": tc.timestep,
                    "substeps": int(tc.substeps)},
        "action": {"dim": task.num_actions, "joint_order": list(JOINT_NAMES), "scale_rad": float(tc.action.scale),
                   "ema_alpha": float(tc.action.alpha),
                   "pipeline": "u = scale*clip(a,-1,1); d = alpha*u + (1-alpha)*d_prev; q* = clamp(q*_prev + d, lower, upper)",
                   "joint_lower_rad": task.q_lower.tolist(), "joint_upper_rad": task.q_upper.tolist(),
                   "kp": float(tc.kp), "kv": float(tc.kv)},
        "network": {"actor_hidden_dims": list(cfg.actor.hidden_dims), "rnn_type": cfg.actor.rnn_type
                    if cfg.actor.recurrent else None, "rnn_hidden_dim": int(cfg.actor.rnn_hidden_dim),
                    "rnn_num_layers": int(cfg.actor.rnn_num_layers) if cfg.actor.recurrent else 0},
    }


def export_run(run_dir, out=None, checkpoint=None, steps: int = 60, tol: float = 1e-5) -> dict:
    """Export a run (module docstring); returns ``{"dir", "files", "parity"}``. Raises
    ``RuntimeError`` when parity exceeds ``tol`` (nothing is written then)."""
    import yaml

    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / "export"
    cfg, env, runner, policy = load_policy(run_dir, checkpoint, num_envs=1)
    obs, starts = record_observations(env, policy, steps)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=out.name + ".", dir=out.parent))
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            runner.export_policy_to_jit(str(tmp), "policy.pt")
            runner.export_policy_to_onnx(str(tmp), "policy.onnx")
        parity = check_parity(policy, tmp / "policy.pt", tmp / "policy.onnx", obs, starts)
        worst = max(v for k, v in parity.items() if k.endswith(("actions", "hidden")))
        parity["tol"] = tol
        parity["ok"] = worst <= tol
        if not parity["ok"]:
            raise RuntimeError(f"export parity: max difference {worst:.3g} exceeds {tol:g} ({parity})")
        (tmp / "policy.yaml").write_text(yaml.safe_dump(sidecar(cfg, env), sort_keys=False))
        (tmp / "parity.json").write_text(json.dumps(parity, indent=1))
        replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {"dir": out, "files": sorted(p.name for p in out.iterdir()), "parity": parity}


def replace_dir(tmp: Path, out: Path) -> None:
    """Move the finished directory ``tmp`` to ``out``, replacing an existing ``out`` only
    after ``tmp`` is complete (the old one is renamed aside, then removed)."""
    if out.exists():
        old = out.with_name(out.name + ".old")
        shutil.rmtree(old, ignore_errors=True)
        out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old)
    else:
        tmp.rename(out)
