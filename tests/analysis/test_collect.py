"""Latent collection and the two analyses end to end on short-trained ball-balancing runs."""

import json

import numpy as np
import pytest
import torch

from copskin.analysis.clusters import silhouette, silhouette_over_time
from copskin.analysis.collect import CollectConfig, LatentReader, collect_latents
from copskin.analysis.experiments import MassAnalysis, ProbeAnalysis
from copskin.analysis.latents import LatentSet
from copskin.analysis.probe import fit_probe, probe_scores

torch.set_num_threads(1)

NAMES = ("ball_x", "ball_y", "ball_vx", "ball_vy")


@pytest.fixture(scope="module")
def collected(balance_run):
    # 2 chunks (4 + 4 environments, the last cut to 6 trajectories), 1.5 s = 30 control steps
    return collect_latents(balance_run, CollectConfig(trajectories=6, seconds=1.5, batch=4, critic=True), console=False)


def test_collected_shapes_alive_prefix_and_padding(collected):
    ds = collected
    assert ds.latents.shape == (6, 30, 32) and ds.critic_latents.shape == (6, 30, 32)
    assert ds.states.shape == (6, 30, 4) and ds.state_names == NAMES and ds.dt == pytest.approx(0.05)
    # alive is a prefix of every trajectory; an untrained policy drops the ball within the 1.5 s
    assert ds.alive[:, 0].all()
    assert np.all(np.diff(ds.alive.astype(int), axis=1) <= 0)
    ended = ds.steps < 30
    assert ended.any()
    # the episode cap is raised above the trajectory: a trajectory ends only by a fall here
    np.testing.assert_array_equal(ds.variables["fell"] == 1.0, ended)
    assert not ds.variables["diverged"].any() and not ds.variables["time_out"].any()
    # after its end a trajectory is padding: zeros, never a sample
    dead = ~ds.alive
    assert dead.any()
    assert np.all(ds.latents[dead] == 0) and np.all(ds.states[dead] == 0) and np.all(ds.critic_latents[dead] == 0)
    # a GRU state is a convex mix of tanh outputs started at 0: |h| < 1
    assert np.abs(ds.latents[ds.alive]).max() < 1.0
    assert ds.meta["latent"] == "rnn_hidden" and ds.meta["arch"] == "gru"


def test_first_state_is_the_drawn_ball_offset_at_rest(collected):
    ds = collected
    # at t = 0 the ball was just placed at its drawn plate-frame offset, at rest
    np.testing.assert_allclose(ds.states[:, 0, 0], ds.variables["ball_x0"], atol=1e-12)
    np.testing.assert_allclose(ds.states[:, 0, 1], ds.variables["ball_y0"], atol=1e-12)
    np.testing.assert_allclose(ds.states[:, 0, 2:], 0.0, atol=1e-12)
    assert np.abs(ds.states[:, 0, :2]).max() <= 0.05 * 0.3 + 1e-12  # ball_offset × ball_offset_scale
    lo, hi = 0.05, 0.25
    assert np.all((ds.variables["ball_mass"] >= lo) & (ds.variables["ball_mass"] <= hi))
    assert len(np.unique(ds.variables["ball_mass"])) == 6  # randomized per trajectory


def test_collection_is_reproducible_and_fixed_mass_is_simulated(balance_run, collected):
    again = collect_latents(balance_run, CollectConfig(trajectories=6, seconds=1.5, batch=4, critic=True),
                            console=False)
    np.testing.assert_array_equal(again.latents, collected.latents)
    np.testing.assert_array_equal(again.states, collected.states)
    fixed = collect_latents(balance_run, CollectConfig(trajectories=3, seconds=0.5, batch=3,
                                                      overrides={"ball_mass": (0.15, 0.15)}), console=False)
    np.testing.assert_array_equal(fixed.variables["ball_mass"], 0.15)  # read back from the MuJoCo model


def test_latent_is_the_input_of_the_action_head(balance_run, balance_mlp_run):
    """For both architectures, the recorded latent fed through the actor's head reproduces the
    deterministic action: it is exactly what the policy acts on."""
    from copskin.rl.runner import load_policy

    for run, dim in ((balance_run, 32), (balance_mlp_run, 24)):
        _, env, _, policy = load_policy(run, num_envs=3)
        reader = LatentReader(policy)
        policy.reset()
        obs = env.get_observations()
        with torch.no_grad():
            for _ in range(3):
                a = policy(obs)
                z = reader.read()
                assert z.shape == (3, dim)
                if reader.recurrent:
                    head = policy.distribution.deterministic_output(policy.mlp(z))
                else:
                    head = policy.distribution.deterministic_output(list(policy.mlp.children())[-1](z))
                torch.testing.assert_close(head, a)
                obs, *_ = env.step(a)
        reader.close()


def test_mlp_run_records_its_last_hidden_layer(balance_mlp_run):
    ds = collect_latents(balance_mlp_run, CollectConfig(trajectories=3, seconds=0.5, batch=3), console=False)
    assert ds.meta["latent"] == "mlp_last_hidden" and ds.meta["history"] == 3
    assert ds.latents.shape == (3, 10, 24)
    assert ds.latents[ds.alive].min() >= -1.0  # ELU activations are > -1


def test_probe_and_silhouette_use_only_alive_steps(collected):
    ds = collected
    dirty = LatentSet(ds.latents.copy(), ds.states.copy(), ds.state_names, ds.dt, ds.alive)
    dirty.latents[~ds.alive] = np.nan      # padding that would poison any sum it entered
    dirty.states[~ds.alive] = 1e6
    train, test = ds.select(np.arange(4)), ds.select(np.arange(4, 6))
    dtrain, dtest = dirty.select(np.arange(4)), dirty.select(np.arange(4, 6))
    clean = probe_scores(fit_probe(train, folds=2), test)
    assert probe_scores(fit_probe(dtrain, folds=2), dtest) == clean
    assert all(np.isfinite(v["r2"]) and np.isfinite(v["rmse"]) for v in clean.values())
    # silhouette at step t: only the trajectories alive at t
    labels = np.array([0.05, 0.15, 0.05, 0.15, 0.05, 0.15])
    ds_l = LatentSet(dirty.latents, dirty.states, NAMES, ds.dt, ds.alive, labels)
    sil = silhouette_over_time(ds_l)
    for t in range(ds.latents.shape[1]):
        a = ds.alive[:, t]
        _, counts = np.unique(labels[a], return_counts=True)
        if len(counts) == 2 and counts.min() >= 2:
            assert sil[t] == pytest.approx(silhouette(ds.latents[a, t], labels[a]), abs=1e-12)
        else:
            assert np.isnan(sil[t])


def test_analyze_probe_and_mass_end_to_end(balance_run, tmp_path):
    from copskin.cli import main

    out = tmp_path / "an"
    assert main(["analyze", "probe", str(balance_run), "--train", "8", "--test", "4", "--seconds", "1",
                 "--batch", "8", "--critic", "--out", str(out)]) == 0
    for f in ("probe.json", "probe.md", "probe.png", "probe.yaml", "latents_train.npz", "latents_test.npz"):
        assert (out / f).exists(), f
    assert (out / "probe.png").stat().st_size > 10_000
    res = json.loads((out / "probe.json").read_text())
    test = LatentSet.load(out / "latents_test.npz")
    train = LatentSet.load(out / "latents_train.npz")
    assert train.num_trajectories == 8 and test.num_trajectories == 4 and train.latents.shape[1] == 20
    assert res["train"]["alive_steps"] == int(train.alive.sum()) and res["test"]["alive_steps"] == int(test.alive.sum())
    y = test.states[test.alive]
    for i, name in enumerate(NAMES):
        s = res["scores"][name]
        assert np.isfinite(s["rmse"]) and np.isfinite(s["r2"]) and s["rmse"] >= 0 and s["r2"] <= 1
        # RMSE² = (1 − r²) · Var(y) on the test steps (population variance)
        assert s["rmse"] ** 2 == pytest.approx((1 - s["r2"]) * y[:, i].var(), rel=1e-6)
        assert np.isfinite(res["critic"]["scores"][name]["r2"])
    assert res["latent"] == "rnn_hidden" and res["latent_dim"] == 32
    md = (out / "probe.md").read_text()
    assert "| paper | RMSE | 0.013 | 0.019 | 0.059 | 0.065 |" in md
    assert f"| | r² | {res['scores']['ball_x']['r2']:.2f} |" in md

    assert main(["analyze", "mass", str(balance_run), "--masses", "0.05", "0.25", "--trajectories", "4",
                 "--seconds", "1", "--batch", "4", "--times", "0", "0.4", "--min-alive", "2", "--out", str(out)]) == 0
    assert (out / "mass.png").stat().st_size > 10_000
    m = json.loads((out / "mass.json").read_text())
    ds = LatentSet.load(out / "latents_mass.npz")
    np.testing.assert_array_equal(ds.labels, np.repeat([0.05, 0.25], 4))
    np.testing.assert_array_equal(ds.variables["ball_mass"], ds.labels)  # the simulated masses
    assert len(m["silhouette"]) == 20 and len(m["pca_explained_ratio"]) == 2
    for t, s in enumerate(m["silhouette"]):
        enough = all(ds.alive[ds.labels == g, t].sum() >= 2 for g in (0.05, 0.25))
        assert (s is not None) == enough
        assert s is None or -1 <= s <= 1
    assert m["alive_by_mass"]["0.05"] == ds.alive[:4].sum(0).tolist()

    assert main(["analyze", "collect", str(balance_run), "--trajectories", "2", "--seconds", "0.5", "--mass", "0.2",
                 "--out", str(out / "c.npz")]) == 0
    c = LatentSet.load(out / "c.npz")
    assert c.latents.shape == (2, 10, 32) and np.all(c.variables["ball_mass"] == 0.2)
    assert c.meta["collect"]["overrides"] == {"ball_mass": [0.2, 0.2]} and c.meta["run"] == str(balance_run)


def test_bad_settings_are_rejected(tmp_path):
    with pytest.raises(ValueError, match="trajectories"):
        CollectConfig(trajectories=0).validate()
    with pytest.raises(ValueError, match="run.yaml"):
        collect_latents(tmp_path, CollectConfig(trajectories=1), console=False)
    with pytest.raises(ValueError, match="masses"):
        MassAnalysis(masses=(0.05, 0.05)).validate()
    with pytest.raises(ValueError, match="rollout"):
        ProbeAnalysis(test=4, rollout=4).validate()


def test_endings_are_classified_once_and_in_order():
    """Five environments, one step: live+diverged (diverged wins over a time-out), live+time-out,
    live+terminated, live and not done, already ended (ignored)."""
    from copskin.analysis.collect import _record_endings

    live = torch.tensor([True, True, True, True, False])
    dones = torch.tensor([1, 1, 1, 0, 1])
    extras = {"time_outs": torch.tensor([1, 1, 0, 0, 0]), "diverged": torch.tensor([1, 0, 0, 0, 0]),
              "terminated": torch.tensor([0, 0, 1, 0, 1])}
    how = {k: torch.zeros(5, dtype=torch.bool) for k in ("fell", "diverged", "time_out")}
    _record_endings(how, dones, extras, live)
    assert how["diverged"].tolist() == [True, False, False, False, False]
    assert how["time_out"].tolist() == [False, True, False, False, False]
    assert how["fell"].tolist() == [False, False, True, False, False]
    # without "terminated" / "diverged" keys: any done that is not a time-out is a fall
    how = {k: torch.zeros(5, dtype=torch.bool) for k in ("fell", "diverged", "time_out")}
    _record_endings(how, dones, {"time_outs": extras["time_outs"]}, live)
    assert how["fell"].tolist() == [False, False, True, False, False] and not how["diverged"].any()
    assert how["time_out"].tolist() == [True, True, False, False, False]


def test_chunks_pad_with_zeros_and_the_bar_counts_every_step():
    from copskin.analysis.collect import _progress_ticker, _stack_padded

    steps = [torch.full((2, 3), float(t + 1)) for t in range(2)]
    out = _stack_padded(steps, 4)
    assert out.shape == (2, 4, 3) and np.all(out[:, :2] == [[1.0] * 3, [2.0] * 3]) and np.all(out[:, 2:] == 0)
    alive = _stack_padded([torch.ones(2, dtype=torch.bool)], 3)
    assert alive.dtype == bool and alive.tolist() == [[True, False, False]] * 2

    class Bar:  # the part of rich's Progress the ticker uses
        def __init__(self):
            self.done = 0

        def add_task(self, description, total):
            self.total = total
            return 7

        def update(self, task, advance):
            assert task == 7
            self.done += advance

    bar = Bar()
    tick = _progress_ticker(bar, "collect", 10)
    tick(1)
    tick(9)
    assert bar.total == 10 and bar.done == 10
    _progress_ticker(None, "collect", 10)(3)  # no bar: nothing to advance
