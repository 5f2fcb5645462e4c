"""Insertion through the emulated world: the referee is the task's own success and failure
tests, the pads that hold the peg feed the world's skin, and with no gap the world gives the
simulator's outcomes (copskin/hardware/world_tasks.py, world_eval.py)."""

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from copskin.hardware.world_config import WorldConfig

pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parents[2]
INS = ROOT / "policies" / "insertion" / "cop"
BAL = ROOT / "policies" / "balance" / "cop"
TIPS = ["index_tip", "middle_tip", "ring_tip", "thumb_tip"]


class _Const:
    """A scripted policy: the same action every tick, in the simulator (``policy(obs)``) and
    through the deploy loop (``act(obs)``)."""

    def __init__(self, value: float):
        self.a = np.full(16, float(np.float32(value)))  # the simulator's actions are float32: the same numbers

    def __call__(self, obs):
        return torch.as_tensor(self.a, dtype=torch.float32).expand(obs["actor"].shape[0], 16)

    def act(self, obs):
        return self.a.copy()

    def reset(self, dones=None):
        pass


def _task(num_envs: int, shape: str = "circle", index: int = 0, **over):
    """The simulator's evaluation batch of the protocol's condition ``index`` (its seed)."""
    from copskin.rl.config import RunConfig
    from copskin.rl.protocol import EVAL_SEED_OFFSET
    from copskin.rl.runner import base_env, make_env

    cfg = RunConfig.load(INS / "run.yaml")
    return base_env(make_env(cfg, seed_offset=EVAL_SEED_OFFSET + index, num_envs=num_envs, shape=shape, **over))


# ---- the referee -------------------------------------------------------------------------------
def test_referee_agrees_with_the_insertion_tasks_tests_on_constructed_states():
    """Five states built in the task's own batch — as reset (held), the goal moved onto the
    held peg (success), the peg 6 cm below the grasp (dropped), the peg tilted 1.2 rad (tilted),
    the fingers opened with the peg in place (released after release_s) — judged at six
    boundaries by InsertionTask (update_episode_state, success, dropped, terminated) and by the
    world's referee on each environment's MjData: the same verdicts, boundary by boundary."""
    from copskin.hardware.world_tasks import InsertionReferee
    from copskin.tasks.quat import quat_mul_t, rpy_quat_t

    task = _task(5)
    qa, b = task.qa, task.backend
    task.hole_pos[1] = task.peg_pos()[1].clone()  # the goal where the held peg is
    qpos = b.qpos
    qpos[2, qa + 2] -= 0.06
    z = torch.zeros(1, dtype=torch.float64)
    qpos[3, qa + 3:qa + 7] = quat_mul_t(rpy_quat_t(torch.full((1,), 1.2, dtype=torch.float64), z, z),
                                        qpos[3:4, qa + 3:qa + 7])[0]
    qpos[4, task.qpos_ids] = 0.0  # open hand: the fingers leave the peg where it is
    b.forward()
    task._refresh_contact()
    refs = []
    for j in range(5):
        m, d = task.render_data(j)
        refs.append((InsertionReferee.of_task(task, j, m), d))
    s0 = [r.tests(d) for r, d in refs]
    # the constructed states are what they claim to be (by the referee's state tests) ...
    assert [s["held"] for s in s0] == [True, True, False, False, False]
    assert [s["reached"] for s in s0] == [False, True, False, False, False]
    assert [s["left_grasp"] for s in s0] == [False, False, True, True, False]
    # ... and the task agrees on each
    assert task.held().tolist() == [s["held"] for s in s0]
    assert task.goal_reached().tolist() == [s["reached"] for s in s0]
    verdicts = {"task": [], "referee": []}
    for k in range(1, 7):
        task.episode_length_buf[:] = k
        task.update_episode_state()
        verdicts["task"].append(task.terminated().tolist())
        verdicts["referee"].append([r(d, k * task.control_dt) for r, d in refs])
        assert [r.success for r, _ in refs] == task.success().tolist()
        assert [bool(r.failure) for r, _ in refs] == task.dropped().tolist()
    assert verdicts["referee"] == verdicts["task"]
    # release: 0.25 s = 5 boundaries unheld; success at the first boundary, at k · dt
    assert [v[4] for v in verdicts["task"]] == [False] * 4 + [True] * 2
    assert refs[4][0].failure == "released" and refs[2][0].failure == refs[3][0].failure == "dropped"
    assert refs[1][0].success_time == pytest.approx(float(task.success_time[1])) == pytest.approx(task.control_dt)
    assert not refs[0][0].success and not refs[0][0].failure


def test_referee_refuses_a_skipped_or_repeated_boundary():
    from copskin.hardware.world_tasks import InsertionReferee

    task = _task(1)
    m, d = task.render_data(0)
    ref = InsertionReferee.of_task(task, 0, m)
    assert ref(d, 0.05) is False
    with pytest.raises(RuntimeError, match=r"expected the next control boundary 0\.100000 s"):
        ref(d, 0.15)
    with pytest.raises(RuntimeError, match="referee: called at t = 0.050000 s"):
        ref(d, 0.05)
    with pytest.raises(ValueError, match="hold_modules"):
        InsertionReferee(m, ["index_tip"], task.cfg, 0.05, task.qa, *([np.zeros(3)] * 2), np.zeros(3),
                         np.array([1.0, 0, 0, 0]), np.zeros(3))


def test_every_boundary_to_the_cap_is_judged_once():
    """A trial that outlives the cap: the deploy loop's world is judged at each of the cap's
    boundaries 1..n exactly once (the referee refuses a skipped one), and the trial scores
    the cap as a time-out, not a success."""
    from copskin.hardware.policy import load_sidecar
    from copskin.hardware.world import WorldSkin
    from copskin.hardware.world_eval import run_world_trial
    from copskin.hardware.world_tasks import task_world, world_task

    task, wt, cfg = _task(1, episode_s=0.5), world_task("insertion"), WorldConfig.ideal()
    w = task_world(task, 0, cfg, TIPS, trial=0, referee=lambda m: wt.referee(task, 0, m))
    rec = run_world_trial(w, load_sidecar(INS / "policy.onnx"), _Const(0.0), WorldSkin.true_calibration(cfg),
                          int(task.max_episode_length), task=wt)
    assert task.max_episode_length == 10 and w.referee.clock.k == 10
    assert rec["time_out"] and not rec["terminated"] and rec["time_s"] == pytest.approx(0.5) and rec["steps"] == 10
    assert not rec["success"] and rec["completion_s"] != rec["completion_s"] and rec["failure"] == ""


# ---- the skin reads the pads that hold the peg -----------------------------------------------
def test_the_grasps_peg_contacts_feed_the_worlds_skin():
    """The insertion scene's pads sense only the peg; the world's skin reads those same
    contact sensors: at the start of a trial the fingertips that hold the peg show through the
    XELA stream as the mapping of their simulated contact (ideal world: no gain, offset, noise)."""
    from copskin.hardware.world_tasks import task_world
    from copskin.hardware.xela import XelaClient

    task = _task(1)
    w = task_world(task, 0, WorldConfig.ideal(), TIPS, trial=0)
    assert w.referee is None
    client = w.connect(lambda url, clock: XelaClient(url, calibration=w.skin.truth, tare_on_connect=False, clock=clock))
    try:
        w.start()
        w.advance_to(0.05)
        frame = client.latest()
        rec = w._lookup(w._c_hist, frame.arrival)
        expect = w.skin.forces(rec)
        got = np.concatenate([frame.module(m) for m in w.layout.names])
        np.testing.assert_allclose(got, expect, atol=2.0 / 700)  # rounding to counts
        per_tip = [np.abs(frame.module(m)).sum() for m in TIPS]
        assert sum(p > 0.05 for p in per_tip) >= 2  # the grasp: at least two tips press the peg
        assert bool(task.held()[0])  # as the task itself says
    finally:
        client.stop()
        w.close()


# ---- with no gap, the simulator's outcomes ---------------------------------------------------
def test_ideal_world_gives_the_simulators_insertion_outcomes():
    """A scripted policy (every joint opening at action −0.1) on the circle's first two
    evaluation trials: in the simulator trial 0 is inserted at 0.80 s and trial 1 released at
    1.15 s. Through the ideal world (mapping skin, no delays, the trial's actuators), the same
    outcomes at the same control boundaries when the safety layer's torque band is lifted. With
    the hand's torque caps, the same outcomes, trial 0's within one control period; the time
    of trial 1's release is not compared. Why: the grasp's targets press the peg harder than the
    caps allow (reference/hardware.md's PWM limits, the simulator's actuator force range too);
    the simulator's actuators saturate but keep the target, the safety layer moves the target
    to q ± cap / kp (torque_limited > 0), so the joints' later path differs, and where the peg
    slips out of a loosening grasp that difference moves the release by several boundaries
    (measured: 0.85 s with the caps, 1.1 s with the action changed by 1.5e-9)."""
    from copskin.hardware.world_eval import evaluate_in_world
    from copskin.rl.protocol import rollout

    # the plain hole (lead_in 0), on which these two outcomes and times were measured
    over = {"randomization.hand_dof": 0.0, "eval_cap_s": 2.0, "lead_in": 0.0}
    pol = _Const(-0.1)
    sim = rollout(pol, _task(10, episode_s=2.0, lead_in=0.0, **{"randomization.hand_dof": 0.0}))
    assert sim["success"][:2].tolist() == [True, False]
    kw = dict(trials=2, write=False, conditions=["circle"], policy=pol, overrides=over)
    exact = evaluate_in_world(INS, WorldConfig.ideal(), torque_caps=np.full(16, 100.0), **kw)
    w = exact["trials"]["circle"]
    assert w["time_s"] == pytest.approx(sim["time_s"][:2].tolist(), abs=1e-9)
    assert w["success"] == sim["success"][:2].tolist() and w["terminated"] == [True, True]
    assert w["completion_s"][0] == pytest.approx(float(sim["completion_s"][0]))
    assert all(d["safety"]["torque_limited"] == 0 for d in exact["details"]["circle"])
    assert [d["failure"] for d in exact["details"]["circle"]] == ["", "released"]
    hand = evaluate_in_world(INS, WorldConfig.ideal(), **kw)
    h = hand["trials"]["circle"]
    assert h["success"] == sim["success"][:2].tolist()
    assert h["time_s"][0] == pytest.approx(float(sim["time_s"][0]), abs=0.05 + 1e-9)
    assert sum(d["safety"]["torque_limited"] for d in hand["details"]["circle"]) > 0
    # the summary rows are the simulator protocol's: success rate and completion time
    row = {r["condition"]: r for r in exact["rows"]}
    assert row["circle"]["success_rate"] == 0.5 and row["overall"]["trials"] == 2
    assert row["circle"]["completion_mean"] == pytest.approx(w["completion_s"][0])


# ---- the command --------------------------------------------------------------------------------
def test_cli_emulator_insertion_end_to_end(tmp_path, monkeypatch):
    """`copskin eval policies/insertion/cop --world emulator --shape circle --group nominal`: one short trial
    through the default real world; results under eval_out/insertion/cop/ (the shipped eval/
    untouched), the simulator's rows beside the world's."""
    pytest.importorskip("onnxruntime")
    from copskin.cli import main

    shipped = (INS / "eval" / "results.json").read_bytes()
    monkeypatch.chdir(tmp_path)
    assert main(["eval", str(INS), "--world", "emulator", "--trials", "1", "--shape", "circle", "--group", "nominal",
                 "--set", "eval_cap_s=1.0"]) == 0
    assert hashlib.sha256((INS / "eval" / "results.json").read_bytes()).digest() == hashlib.sha256(shipped).digest()
    out = tmp_path / "eval_out" / "insertion" / "cop"
    res = json.loads((out / "world_real_refined_surface.json").read_text())
    assert res["task"] == "insertion" and res["kind"] == "success" and res["world"]["skin"]["response"] == "elastic"
    tr = res["trials"]["circle"]
    (t,) = tr["time_s"]
    assert 0.05 <= t <= 1.0 and abs(t / 0.05 - round(t / 0.05)) < 1e-9
    assert tr["terminated"] == [t < 1.0] and tr["success"][0] == (tr["completion_s"][0] == tr["completion_s"][0])
    assert res["details"]["circle"][0]["failure"] in ("", "dropped", "released")
    sim = json.loads(shipped)
    assert res["sim"]["paired_rows"][0]["success_rate"] == float(sim["trials"]["circle"]["success"][0])
    assert [r["condition"] for r in res["sim"]["rows"]] == ["circle", "overall"]
    md = (out / "world_real_refined_surface.md").read_text()
    assert "| cop | circle |" in md and "| cop | overall |" in md and "Success rate" in md


@pytest.mark.parametrize("argv, match", [
    ([str(INS), "--shape", "hexagonal"], r"--shape hexagonal: expected one of \['circle', 'diamond'"),
    ([str(INS), "--ball", "tennis"], "--ball: not for a insertion policy"),
    ([str(INS), "--group", "roundtrip"], r"--group roundtrip: expected one of \['nominal', 'ood', 'masked'\]"),
    ([str(INS), "--observation", "oracle", "--group", "masked"], r"--group masked: expected one of \['nominal', 'ood'\]"),
    ([str(BAL), "--shape", "circle"], "--shape: not for a balance policy"),
    ([str(INS), str(BAL)], "RUN: --world emulator evaluates runs of one task at a time"),
])
def test_cli_emulator_refuses_bad_arguments_naming_them(argv, match, capsys):
    from copskin.cli import main

    assert main(["eval", *argv, "--world", "emulator"]) == 2
    assert pytest.importorskip("re").search(match, capsys.readouterr().err)


def test_evaluate_in_world_refuses_conditions_it_does_not_run():
    from copskin.hardware.world_eval import evaluate_in_world

    with pytest.raises(ValueError, match=r"conditions: unknown \['roundtrip/circle'\]; expected names from "
                                         r"\['circle'.*'ood/circle'.*'masked/circle'"):
        evaluate_in_world(INS, WorldConfig.ideal(), trials=1, write=False, conditions=["roundtrip/circle"])
    with pytest.raises(ValueError, match=r"conditions: unknown \['masked/circle'\]"):  # the oracle reads no taxels
        evaluate_in_world(INS, WorldConfig.ideal(), trials=1, write=False, conditions=["masked/circle"],
                          observation="oracle")
    with pytest.raises(ValueError, match=r"trials: expected an integer in \[1, 10\]"):
        evaluate_in_world(INS, WorldConfig.ideal(), trials=11, write=False)


def test_ood_and_masked_conditions_in_the_world(monkeypatch):
    """The OOD-init group starts the world from the simulator's OOD reset: with no gap and the
    torque band lifted, a scripted policy's outcomes on ``ood/circle`` are the simulator's
    there. The masked group's deploy observation drops 40 % of the taxels (seeded per trial),
    the nominal group's none."""
    from copskin.hardware import world_eval
    from copskin.rl.protocol import rollout

    over = {"randomization.hand_dof": 0.0, "eval_cap_s": 1.0}
    pol = _Const(-0.1)
    # ood/circle is the protocol's condition 6: its seed
    sim = rollout(pol, _task(2, index=6, episode_s=1.0, init="ood", **{"randomization.hand_dof": 0.0}))
    masks = []

    class Recording(world_eval.ObservationBuilder):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            masks.append((self.taxel_mask, kw["mask_seed"]))

    monkeypatch.setattr(world_eval, "ObservationBuilder", Recording)
    res = world_eval.evaluate_in_world(INS, WorldConfig.ideal(), trials=2, sim_trials=2, write=False, policy=pol,
                                       overrides=over, conditions=["ood/circle", "masked/circle"],
                                       torque_caps=np.full(16, 100.0))
    w = res["trials"]["ood/circle"]
    assert w["success"] == sim["success"][:2].tolist()
    assert w["time_s"] == pytest.approx(sim["time_s"][:2].tolist(), abs=1e-9)
    assert min(w["time_s"]) < 0.9  # a trial ends well before the cap: the times discriminate
    assert res["groups"] == {"ood/circle": "ood", "masked/circle": "masked"}
    # protocol order: ood/circle is condition 6, masked/circle 12; seeds 1000 i + j
    assert masks == [(0.0, 6000), (0.0, 6001), (0.4, 12000), (0.4, 12001)]
    assert {r["condition"] for r in res["sim"]["paired_rows"]} >= {"ood/circle", "masked/circle"}
