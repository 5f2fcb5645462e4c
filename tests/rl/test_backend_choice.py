"""Choosing the physics backend: ``copskin train --backend``, the gpu preset's default, the
run config and make_env; clear one-line errors where MuJoCo Warp or CUDA is missing."""

import pytest
import torch

from copskin.errors import UsageError
from copskin.rl.config import RunConfig, preset

try:
    import mujoco_warp  # noqa: F401

    HAS_WARP = True
except ImportError:
    HAS_WARP = False


def _args(*extra):
    from copskin.cli import build_parser

    return build_parser("train").parse_args(["train", "--task", "balance", "--num-envs", "2", *extra])


def test_default_is_batch_and_backend_is_saved(tmp_path):
    from copskin.cli.train import config_from_args

    assert preset("cpu").backend == "batch"
    assert config_from_args(_args()).backend == "batch"
    cfg = preset("cpu", backend="warp")
    cfg.save(tmp_path / "run.yaml")
    assert RunConfig.load(tmp_path / "run.yaml").backend == "warp"
    with pytest.raises(ValueError, match="RunConfig backend"):
        preset("cpu", backend="physx")


def test_gpu_preset_picks_warp_only_with_cuda():
    from copskin.sim.warp_backend import warp_cuda_available

    cuda = warp_cuda_available()
    assert preset("gpu").backend == ("warp" if cuda else "batch")
    assert preset("gpu", backend="batch").backend == "batch"


@pytest.mark.skipif(not HAS_WARP, reason="MuJoCo Warp not installed: pip install 'copskin[warp]'")
def test_warp_without_cuda_is_a_one_line_usage_error():
    from copskin.cli.train import config_from_args
    from copskin.sim.warp_backend import warp_cuda_available

    if warp_cuda_available() and torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    with pytest.raises(UsageError, match="--backend warp: .*CUDA") as exc:
        config_from_args(_args("--backend", "warp"))
    assert "\n" not in str(exc.value)
    # Warp's CPU device, asked for explicitly, is accepted (slow; for tests)
    cfg = config_from_args(_args("--backend", "warp", "--set", "warp_device=cpu"))
    assert cfg.backend == "warp"


def test_missing_mujoco_warp_is_a_one_line_error(monkeypatch):
    import builtins

    from copskin.cli.train import check_backend
    from copskin.sim.warp_backend import require_warp

    real = builtins.__import__

    def no_warp(name, *a, **k):
        if name.split(".")[0] in ("mujoco_warp", "warp"):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_warp)
    with pytest.raises(ImportError, match=r"copskin\[warp\]") as exc:
        require_warp()
    assert "\n" not in str(exc.value)
    with pytest.raises(UsageError, match=r"--backend warp: .*copskin\[warp\]"):
        check_backend(preset("cpu", backend="warp"))


@pytest.mark.skipif(not HAS_WARP, reason="MuJoCo Warp not installed: pip install 'copskin[warp]'")
def test_make_env_builds_the_warp_backend():
    from copskin.rl.runner import make_env
    from copskin.sim.mirror import HostMirror

    cfg = preset("cpu", task="balance", num_envs=2, backend="warp", task_overrides={"warp_device": "cpu"})
    assert not isinstance(make_env(cfg).backend, HostMirror)  # evaluation & co: the CPU reference
    env = make_env(cfg, backend=cfg.backend)                  # what train() builds
    assert isinstance(env.backend, HostMirror) and env.backend.dev.device == "cpu"
    obs, rew, dones, _ = env.step(torch.zeros(2, 16))
    assert torch.isfinite(obs["actor"]).all() and not dones.any()


def test_the_recipe_trains_every_stage_on_the_chosen_backend(monkeypatch, tmp_path):
    """``--recipe teacher-student --backend B --device D``: teacher, distillation and fine-tuning
    all train on ``B`` with the learner on ``D`` (the stages are captured, not run)."""
    from copskin.cli import build_parser
    from copskin.cli.train import run
    from copskin.rl import recipe

    seen, sizes = [], []

    def fake_stage(cfg, run_dir, iterations, console):
        seen.append((cfg.stage, cfg.backend, cfg.device, cfg.task_overrides.get("warp_device")))
        sizes.append((cfg.preset, cfg.num_envs, cfg.nthread))
        return tmp_path / f"{cfg.stage}.pt"

    monkeypatch.setattr(recipe, "_run_stage", fake_stage)
    # the distillation reads the teacher's run.yaml: the teacher stage's config stands in for it
    monkeypatch.setattr("copskin.rl.config.RunConfig.load",
                        staticmethod(lambda path: recipe._teacher_cfg("insertion", 0, recipe.RecipeConfig(), {}, 1)))
    argv = ["train", "--task", "insertion", "--recipe", "teacher-student", "--recipe-set", "finetune_iterations=5",
            "--out", str(tmp_path / "runs")]
    run(build_parser("train").parse_args(argv))
    assert [s[:3] for s in seen] == [("teacher", "batch", "cpu"), ("distill", "batch", "cpu"),
                                     ("finetune", "batch", "cpu")]
    assert sizes == [("cpu", 512, 1), ("cpu", 256, 1), ("cpu", 128, 1)]
    # --preset gpu reaches every stage (its envs and threads; the device and backend as given)
    seen.clear(), sizes.clear()
    run(build_parser("train").parse_args(argv + ["--preset", "gpu", "--device", "cpu", "--backend", "batch"]))
    assert [s[:3] for s in seen] == [(st, "batch", "cpu") for st in ("teacher", "distill", "finetune")]
    assert sizes == [("gpu", 4096, 16)] * 3
    if HAS_WARP:
        seen.clear()
        run(build_parser("train").parse_args(argv + ["--backend", "warp", "--set", "warp_device=cpu"]))
        assert seen == [(st, "warp", "cpu", "cpu") for st in ("teacher", "distill", "finetune")]
