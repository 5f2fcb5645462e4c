"""Real (MuJoCo) tasks for the rl tests: the tasks suite's DropTask (a ball dropped on the
palm-up hand) and CatchTask, its variant with a success condition (the ball at rest on the
palm ends the episode successfully), registered in ``copskin.tasks``."""

import importlib.util
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)

_NAME = "copskin_rl_test_tasks"


def _load_drop():
    if _NAME in sys.modules:
        return sys.modules[_NAME]
    path = Path(__file__).resolve().parents[1] / "tasks" / "conftest.py"
    spec = importlib.util.spec_from_file_location(_NAME, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[_NAME] = mod
    spec.loader.exec_module(mod)

    @dataclass
    class CatchConfig(mod.DropConfig):
        rest_speed: float = 0.05  # m/s

    class CatchTask(mod.DropTask):
        name = "catch"
        Config = CatchConfig

        def success(self):
            v = self.backend.qvel[:, self.ball_v:self.ball_v + 3].norm(dim=-1)
            h = self.ball_pos()[:, 2] - self.palm_z
            return (h < mod.BALL_R + 0.01) & (h > 0) & (v < self.cfg.rest_speed) & (self.episode_length_buf > 5)

        def terminated(self):
            return super().terminated() | self.success()

    mod.CatchConfig, mod.CatchTask = CatchConfig, CatchTask
    return mod


_load_drop()
from copskin import tasks  # noqa: E402

tasks.register("drop", f"{_NAME}:DropTask")
tasks.register("catch", f"{_NAME}:CatchTask")


def small_cfg(task="drop", obs="cop", arch="gru", history=None, **kw):
    """A tiny but complete run config (paper structure, small sizes)."""
    from copskin.rl.config import preset

    kw.setdefault("num_envs", 8)
    kw.setdefault("iterations", 3)
    kw.setdefault("save_interval", 2)
    kw.setdefault("num_steps_per_env", 8)
    cfg = preset("cpu", task=task, obs=obs, arch=arch, history=history, **kw)
    if arch == "gru":
        cfg.actor.rnn_hidden_dim = cfg.critic.rnn_hidden_dim = 32
        cfg.actor.hidden_dims = cfg.critic.hidden_dims = (32, 32)
    else:
        cfg.actor.hidden_dims = cfg.critic.hidden_dims = (64, 32)
    return cfg


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory):
    """One short GRU run on the drop task (shared by eval/export tests)."""
    from copskin.rl.runner import train

    out = tmp_path_factory.mktemp("runs")
    res = train(small_cfg(), out=out, console=False)
    return res["run_dir"]


@pytest.fixture()
def small():
    return small_cfg


@pytest.fixture()
def drop_task():
    mod = _load_drop()

    def make(**kw):
        kw.setdefault("num_envs", 4)
        return mod.DropTask(mod.DropConfig(**kw))
    return make
