"""Curriculum schedule, critic warm-up, distillation and the teacher -> student recipe."""

import json

import pytest
import torch

from copskin.rl.config import CurriculumConfig, RunConfig
from copskin.rl.runner import train


def _rows(run_dir):
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def test_curriculum_levels():
    c = CurriculumConfig(start=0.0, end=1.0, ramp_start=10, ramp_end=20)
    assert [c.level(i) for i in (0, 10, 15, 20, 99)] == [0.0, 0.0, 0.5, 1.0, 1.0]
    assert not CurriculumConfig().enabled and CurriculumConfig().level(0) == 1.0
    step = CurriculumConfig(start=0.2, end=0.8, ramp_start=5, ramp_end=5)
    assert (step.level(4), step.level(5)) == (0.2, 0.8)
    with pytest.raises(ValueError, match="ramp_start"):
        CurriculumConfig(ramp_start=5, ramp_end=2).validate()


def test_curriculum_is_applied_per_iteration_and_logged(tmp_path, small):
    cfg = small(iterations=4, save_interval=1)
    cfg.curriculum = CurriculumConfig(start=0.0, end=1.0, ramp_start=1, ramp_end=3)
    res = train(cfg, run_dir=tmp_path / "r", console=False)
    assert [r["difficulty"] for r in _rows(res["run_dir"])] == [0.0, 0.0, 0.5, 1.0]
    # a resumed run continues the schedule where it stopped
    res = train(cfg, resume=res["run_dir"], iterations=1, console=False)
    assert _rows(res["run_dir"])[-1]["difficulty"] == 1.0


def _actor(path):
    return torch.load(path, weights_only=False)["actor_state_dict"]


def _critic(path):
    return torch.load(path, weights_only=False)["critic_state_dict"]


def _same(a, b):
    return all(torch.equal(a[k], b[k]) for k in a)


def test_init_from_and_critic_warmup_freeze_the_actor_only(tmp_path, small):
    src = train(small(iterations=2, save_interval=1), run_dir=tmp_path / "src", console=False)
    init = src["run_dir"] / "model_1.pt"
    cfg = small(iterations=4, save_interval=1)
    cfg.init_from, cfg.critic_warmup = str(init), 2
    res = train(cfg, run_dir=tmp_path / "ft", console=False)
    d = res["run_dir"]
    assert _same(_actor(init), _actor(d / "model_0.pt")) and _same(_actor(init), _actor(d / "model_1.pt"))
    assert not _same(_critic(init), _critic(d / "model_1.pt"))  # the critic learned meanwhile
    assert not _same(_actor(init), _actor(d / "model_3.pt"))    # then the actor moves
    bad = small(iterations=1)
    bad.init_from = str(tmp_path / "missing.pt")
    with pytest.raises(ValueError, match="init_from"):
        train(bad, run_dir=tmp_path / "bad", console=False)


def test_init_from_std_resets_the_action_std_only(tmp_path, small):
    src = train(small(iterations=1, save_interval=1), run_dir=tmp_path / "src", console=False)
    init = src["run_dir"] / "model_0.pt"
    cfg = small(iterations=1, save_interval=1)
    cfg.init_from, cfg.init_from_std, cfg.critic_warmup = str(init), 0.37, 1
    d = train(cfg, run_dir=tmp_path / "ft", console=False)["run_dir"]
    a, b = _actor(init), _actor(d / "model_0.pt")
    assert torch.allclose(b["distribution.std_param"], torch.full_like(b["distribution.std_param"], 0.37))
    assert not torch.allclose(a["distribution.std_param"], b["distribution.std_param"])
    assert all(torch.equal(a[k], b[k]) for k in a if k != "distribution.std_param")
    with pytest.raises(ValueError, match="init_from_std"):
        RunConfig(init_from_std=-1.0).validate()


def test_teacher_rl_overrides_reach_the_teacher_stage_only():
    from copskin.rl.recipe import RecipeConfig, _teacher_cfg

    rc = RecipeConfig(teacher_rl={"ppo.entropy_coef": 0.0, "init_from_std": 0.5})
    cfg = _teacher_cfg("drop", 0, rc, {}, 1)
    assert (cfg.ppo.entropy_coef, cfg.init_from_std) == (0.0, 0.5)
    assert _teacher_cfg("drop", 0, RecipeConfig(), {}, 1).ppo.entropy_coef == 0.005
    with pytest.raises(ValueError, match="teacher_rl 'ppo.entropy'"):
        _teacher_cfg("drop", 0, RecipeConfig(teacher_rl={"ppo.entropy": 0.0}), {}, 1)


def test_teacher_actor_reads_the_teacher_group(tmp_path, small):
    cfg = small(iterations=1, arch="mlp", history=1)
    cfg.actor_obs = "teacher"
    assert cfg.name.startswith("teacher-")
    assert cfg.rsl_rl_dict()["obs_groups"]["actor"] == ["teacher"]
    with pytest.raises(ValueError, match="actor_obs"):
        RunConfig(actor_obs="oracle").validate()


def test_distillation_learns_to_imitate_the_teacher(tmp_path, small):
    """The GRU student's behaviour loss falls while it imitates a (fixed) teacher, and the
    teacher in the distillation checkpoint is the teacher run's actor, unchanged."""
    tcfg = small(iterations=2, arch="mlp", history=1, save_interval=1)
    tcfg.actor_obs = "teacher"
    teacher = train(tcfg, run_dir=tmp_path / "teacher", console=False)
    tck = teacher["run_dir"] / "model_1.pt"
    cfg = small(iterations=12, save_interval=4, num_envs=16)
    cfg.algorithm, cfg.teacher, cfg.teacher_model = "distillation", str(tck), tcfg.actor
    cfg.num_steps_per_env = 16
    cfg.distill.learning_rate = 3e-3
    res = train(cfg, run_dir=tmp_path / "student", console=False)
    loss = [r["loss"]["behavior"] for r in _rows(res["run_dir"])]
    assert len(loss) == 12
    assert sum(loss[-3:]) / 3 < 0.6 * sum(loss[:3]) / 3, loss
    saved = torch.load(res["run_dir"] / "model_11.pt", weights_only=False)
    assert _same(saved["teacher_state_dict"], _actor(tck))
    # a distillation run needs its teacher
    with pytest.raises(ValueError, match="teacher"):
        RunConfig(algorithm="distillation").validate()


def test_recipe_runs_every_stage_and_resumes(tmp_path, small):
    """The recipe on the test task: teacher, distilled student, fine-tuned student; rerunning
    with larger budgets continues each stage."""
    from copskin.rl.recipe import RecipeConfig, stage_dirs, teacher_student

    rc = RecipeConfig(teacher_iterations=2, teacher_envs=8, teacher_ramp=(0, 1),
                      distill_iterations=2, distill_envs=8, finetune_iterations=2, finetune_envs=8, finetune_warmup=1)
    dirs = teacher_student("drop", "cop", seed=0, out=tmp_path, rc=rc, console=False)
    assert dirs == stage_dirs(tmp_path, "drop", "cop", 0)
    for stage in ("teacher", "distill", "finetune"):
        rows = _rows(dirs[stage])
        assert [r["stage"] for r in rows] == [stage] * 2
    assert RunConfig.load(dirs["distill"] / "run.yaml").algorithm == "distillation"
    rc.distill_iterations = 3
    teacher_student("drop", "cop", seed=0, out=tmp_path, rc=rc, console=False)
    assert len(_rows(dirs["teacher"])) == 2              # done: untouched
    assert [r["iteration"] for r in _rows(dirs["distill"])] == [0, 1, 2]
    assert (dirs["distill"] / "model_2.pt").exists()



def test_ship_makes_a_run_directory_without_optimizer_that_evaluates_the_same(tmp_path, small):
    """A shipped distilled student (export + run files + slim checkpoint) evaluates exactly as
    its run does, and its checkpoint has no optimizer state."""
    from copskin.rl.checks import compare
    from copskin.rl.ship import ship

    tcfg = small(iterations=1, arch="mlp", history=1)
    tcfg.actor_obs = "teacher"
    teacher = train(tcfg, run_dir=tmp_path / "teacher", console=False)
    cfg = small(iterations=2, save_interval=1)
    cfg.algorithm, cfg.teacher, cfg.teacher_model = "distillation", str(teacher["run_dir"] / "model_0.pt"), tcfg.actor
    run = train(cfg, run_dir=tmp_path / "student", console=False)["run_dir"]
    r = ship(run, tmp_path / "policies" / "drop" / "cop")
    out = r["dir"]
    for f in ("policy.onnx", "policy.pt", "policy.yaml", "parity.json", "run.yaml", "task.yaml", "model_1.pt"):
        assert f in r["files"], r["files"]
    saved = torch.load(out / "model_1.pt", weights_only=False)
    assert "optimizer_state_dict" not in saved and "student_state_dict" in saved
    # 0.5 s episodes (25 steps; the task's 2 s only repeat the same check): equal returns mean
    # the shipped actor acts as the run's did at every step
    a, b = compare(run, trials=4, episode_s=0.5), compare(out, trials=4, episode_s=0.5)
    assert a["trained"] == b["trained"]
    # a PPO run ships the same way (actor and critic, no optimizer)
    plain = train(small(iterations=1), run_dir=tmp_path / "plain", console=False)["run_dir"]
    ppo = ship(plain, tmp_path / "policies" / "drop" / "plain")
    assert "optimizer_state_dict" not in torch.load(ppo["dir"] / "model_0.pt", weights_only=False)
    assert compare(plain, trials=4, episode_s=0.5)["trained"] == compare(ppo["dir"], trials=4, episode_s=0.5)["trained"]
    with pytest.raises(ValueError, match="run.yaml"):
        ship(tmp_path, tmp_path / "x")


def test_mixed_distillation_executes_the_teacher_with_probability_beta(tmp_path, small):
    """β falls linearly to 0; at β = 1 the executed actions are the teacher's (clipped), at
    β = 0 the student's; the labels are always the clipped teacher's."""
    from tensordict import TensorDict

    from copskin.rl.distillation import beta_at
    from copskin.rl.runner import build_runner, make_env

    assert [beta_at(k, 1.0, 4) for k in (0, 2, 4, 9)] == [1.0, 0.5, 0.0, 0.0] and beta_at(7, 0.3, 0) == 0.3
    tcfg = small(iterations=1, arch="mlp", history=1)
    tcfg.actor_obs = "teacher"
    cfg = small(num_envs=64)
    cfg.algorithm, cfg.teacher, cfg.teacher_model = "distillation", "unused.pt", tcfg.actor
    cfg.distill.mix_beta, cfg.distill.mix_updates, cfg.distill.label_clip = 1.0, 2, 0.5
    assert cfg.rsl_rl_dict()["algorithm"]["class_name"] == "copskin.rl.distillation:MixedDistillation"
    env = make_env(cfg)
    alg = build_runner(cfg, env, None, "cpu").alg
    with torch.no_grad():
        for p in alg.teacher.parameters():
            p.mul_(30.0)  # a teacher whose raw outputs leave the action bounds
    obs = env.get_observations()
    a = alg.act(obs)
    lab = alg.transition.privileged_actions
    assert float(lab.abs().max()) <= 0.5 and float((lab.abs() == 0.5).float().mean()) > 0.1
    assert torch.equal(a, lab)
    alg.num_updates = 1
    a = alg.act(obs)
    own = torch.all(a == alg.transition.actions, dim=-1).float().mean()
    assert 0.25 < float(own) < 0.75  # β = 0.5: about half the environments run the student
    alg.num_updates = 2
    assert torch.equal(alg.act(obs), alg.transition.actions)
    plain = small()
    plain.algorithm, plain.teacher = "distillation", "unused.pt"
    assert plain.rsl_rl_dict()["algorithm"]["class_name"] == "Distillation"


def test_recipe_stages_follow_the_preset(tmp_path, monkeypatch):
    """``--preset gpu`` reaches every stage of the recipe (it was ignored: each stage was built
    from the cpu preset): the stages' configs carry the preset and its environment counts, and
    ``--recipe-set`` still overrides them."""
    from copskin.rl import recipe

    seen = {}

    def fake_stage(cfg, run_dir, iterations, console):
        seen[cfg.stage] = cfg
        run_dir.mkdir(parents=True, exist_ok=True)
        cfg.save(run_dir / "run.yaml")
        return run_dir / f"model_{iterations - 1}.pt"

    monkeypatch.setattr(recipe, "_run_stage", fake_stage)
    rc = recipe.RecipeConfig.for_preset("gpu", finetune_iterations=3)
    recipe.teacher_student("drop", "cop", out=tmp_path, rc=rc, console=False, preset_name="gpu", device="cpu",
                           backend="batch")
    assert {s: (c.preset, c.num_envs) for s, c in seen.items()} == {
        "teacher": ("gpu", 4096), "distill": ("gpu", 4096), "finetune": ("gpu", 4096)}
    seen.clear()
    recipe.teacher_student("drop", "cop", out=tmp_path / "cpu", rc=recipe.RecipeConfig(finetune_iterations=3),
                           console=False)
    assert {s: (c.preset, c.num_envs) for s, c in seen.items()} == {
        "teacher": ("cpu", 512), "distill": ("cpu", 256), "finetune": ("cpu", 128)}
    assert recipe.RecipeConfig.for_preset("gpu", teacher_envs=64).teacher_envs == 64
    with pytest.raises(ValueError, match="preset"):
        recipe.RecipeConfig.for_preset("tpu")
