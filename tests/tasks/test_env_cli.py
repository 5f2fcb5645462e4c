"""``copskin env`` (video writing, the verb end to end) and the tasks' demo stage."""

import io

import numpy as np
import pytest
import torch

torch.set_num_threads(1)


def test_write_video_round_trip(tmp_path):
    iio = pytest.importorskip("imageio.v2")
    from copskin.tasks.film import write_video

    frames = [np.full((48, 64, 3), 10 * k, dtype=np.uint8) for k in range(12)]
    out = write_video(frames, tmp_path / "clip.mp4", fps=20)
    assert out == tmp_path / "clip.mp4"
    back = [f for f in iio.get_reader(out)]  # (list() trips on its infinite len hint)
    assert len(back) == 12 and back[0].shape == (48, 64, 3)
    assert abs(float(back[7].mean()) - 70) < 3  # lossy, but the frame content survives
    gif = write_video(frames, tmp_path / "clip.gif", fps=20)
    assert len([f for f in iio.get_reader(gif)]) == 12


def test_env_verb_prints_summary(capsys, monkeypatch):
    from copskin import cli

    assert "env" in cli.VERBS
    rc = cli.main(["env", "balance", "--num-envs", "2", "--seconds", "0.5", "--policy", "random"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "goal_distance" in text and "ball_fallen" in text and "observation dims" in text


def test_env_verb_runs_a_shipped_policy(capsys):
    """``--policy DIR`` runs a shipped policy on its own representation (the table names it),
    and refuses a directory without run.yaml or one trained on another task."""
    from pathlib import Path

    from copskin import cli

    pdir = Path(__file__).resolve().parents[2] / "policies" / "balance" / "vec"
    rc = cli.main(["env", "balance", "--num-envs", "2", "--seconds", "0.3", "--policy", str(pdir)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "obs vec" in text and "ball_fallen" in text
    assert cli.main(["env", "balance", "--seconds", "0.1", "--policy", str(pdir.parent)]) == 2
    assert "expected zero, random, or a directory with run.yaml" in capsys.readouterr().err
    assert cli.main(["env", "insertion", "--seconds", "0.1", "--policy", str(pdir)]) == 2
    assert "trained on task 'balance'" in capsys.readouterr().err


def test_env_verb_video(tmp_path, gl_backend):
    # in a subprocess: MuJoCo reads MUJOCO_GL once, at its first import
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "bal.mp4"
    if gl_backend is None:
        pytest.skip("no offscreen GL backend")
    env = dict(os.environ, MUJOCO_GL=gl_backend, PYTHONPATH=str(root))
    proc = subprocess.run([sys.executable, "-m", "copskin.cli", "env", "balance", "--num-envs", "1", "--seconds",
                           "0.5", "--video", str(out), "--size", "160", "120"],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    iio = pytest.importorskip("imageio.v2")
    frames = [f for f in iio.get_reader(out)]
    assert len(frames) == 11 and frames[0].shape == (120, 160, 3)
    assert frames[0].std() > 5  # a picture, not a blank frame


def test_demo_stage(tmp_path):
    from rich.console import Console

    from copskin.cli.demo.balance import demo_stage

    buf = io.StringIO()
    r = demo_stage(tmp_path, Console(file=buf, width=120), seconds=1.0, num_envs=4)
    assert r["obs_dims"] == {"base": 32, "bin": 36, "mag": 36, "vec": 44, "pos": 44, "taxel": 392, "cop": 56}
    assert set(r["reward_means"]) == {"goal_distance", "plate_contact", "ball_plate_velocity", "plate_position",
                                      "plate_yaw", "ball_fallen", "action_diff"}
    assert r["reward_means"]["action_diff"] == 0.0  # zero actions never change
    assert sum(r["mean_tip_force_N"]) > 0.1         # the plate rests on the sensed tips
    from pathlib import Path

    assert Path(r["figure"]).stat().st_size > 10_000
    assert "time to fall" in buf.getvalue()


def test_video_camera_follows_the_task():
    from copskin import tasks
    from copskin.tasks.film import camera

    ins = tasks.make("insertion", num_envs=1, obs="cop", seed=0)
    ins.reset()
    cam, own = camera(ins), ins.camera(0)
    assert list(cam.lookat) == list(own.lookat) and cam.distance == own.distance
    bal = tasks.make("balance", num_envs=1, obs="cop", seed=0)
    assert list(camera(bal).lookat) == bal.plate_default.tolist()


@pytest.mark.parametrize("name, obs", [("cop", "cop"), ("vec", "vec"), ("base", "base"), ("cop-ppo", "cop"), ("taxel-ppo", "taxel")])
def test_shipped_insertion_policies_load_and_match_their_eval(name, obs):
    """Each shipped insertion policy loads on its own task and representation, and its
    evaluation JSON is the insertion protocol with the 30 s cap (24 conditions, 4 groups)."""
    import json
    from pathlib import Path

    from copskin.rl.runner import load_policy

    pdir = Path(__file__).resolve().parents[2] / "policies" / "insertion" / name
    cfg, env, _, policy = load_policy(pdir, num_envs=2)
    assert cfg.task == "insertion" and cfg.obs == obs
    with torch.inference_mode():
        a = policy(env.get_observations())
    assert a.shape == (2, 16) and bool(torch.isfinite(a).all())
    r = json.loads((pdir / "eval" / "results.json").read_text())
    assert r["eval_cap_s"] == 30.0 and len(r["conditions"]) == 24
    assert {row["group"] for row in r["rows"]} == {"nominal", "ood", "masked", "roundtrip"}
