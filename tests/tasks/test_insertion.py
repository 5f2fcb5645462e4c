"""The insertion task: layout, shapes per environment, Table 6 rewards by hand, Table 7 ranges,
the stored grasps held by contact only, and the task variants."""

import math

import numpy as np
import pytest
import torch

pytest.importorskip("mujoco")

from copskin import tasks  # noqa: E402
from copskin.tasks import shapes as S  # noqa: E402
from copskin.tasks.quat import peg_tilt, quat_mul_t, quat_rotate_t, rpy_quat_t  # noqa: E402

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def env():
    return tasks.make("insertion", 12, "cop", 0, shape="all")


def test_observation_layout(env):
    pipe = env.obs_pipe
    assert env.obs_dims == {"actor": 32 + 24, "critic": 32 + 24 + 11, "teacher": 32 + 24}
    layout = pipe.actor_layout() + env.privileged_layout()
    assert len(layout) == env.obs_dims["critic"]
    assert not any(k.startswith(("peg/", "goal/")) for k in pipe.actor_layout())
    priv = env.privileged()
    np.testing.assert_allclose(priv[:, 7:10], env.hole_pos - env.peg_pos())
    assert torch.isfinite(env.get_observations()["critic"]).all()


def test_shapes_cycle_and_only_one_collides(env):
    m, b = env.model, env.backend
    ct = b.field("geom_contype")
    for i in range(env.num_envs):
        s = S.SHAPES[i % 6]
        assert env.shape_names[i] == s
        for t in S.SHAPES:
            on = t == s
            assert (ct[i, env.ids.head_geoms[t]] != 0) == on
            assert np.all((ct[i, env.ids.wall_geoms[t]] != 0) == on)
        # the peg's mass properties follow the shape (ipos from MuJoCo's one-shape compile)
        _, ipos, _ = env.mass_props[S.SHAPES.index(s)]
        np.testing.assert_allclose(b.field("body_ipos")[i, env.ids.peg_body], ipos)


def test_randomization_in_table_ranges(env):
    cfg, b, ids = env.cfg.randomization, env.backend, env.ids
    mass = b.field("body_mass")[:, ids.peg_body]
    assert np.all((mass >= 0.03) & (mass <= 0.04)) and np.ptp(mass) > 0
    mu = env.dynamic_friction.numpy()
    for col, (lo, hi) in enumerate((cfg.peg_friction, cfg.hole_friction, cfg.hand_friction)):
        assert np.all((mu[:, col] >= lo) & (mu[:, col] <= hi))
    for col, (lo, hi) in enumerate((cfg.peg_friction_static, cfg.hole_friction_static, cfg.hand_friction_static)):
        assert np.all((env.static_friction[:, col].numpy() >= lo) & (env.static_friction[:, col].numpy() <= hi))
    fr = b.field("geom_friction")
    np.testing.assert_allclose(fr[:, env.hand_geoms.numpy(), 0], 0.5 * (mu[:, [0]] + mu[:, [2]]).repeat(len(env.hand_geoms), 1))
    np.testing.assert_allclose(fr[:, env.hole_geoms.numpy(), 0], 0.5 * (mu[:, [0]] + mu[:, [1]]).repeat(len(env.hole_geoms), 1))
    assert np.all(fr[:, env.peg_geoms.numpy(), 0] < 0.1)  # below every partner: max() picks the pair mean
    dpos = b.field("body_pos")[:, ids.palm_body] - env.palm_pos0.numpy()
    assert np.all(np.abs(dpos) <= 0.005) and np.abs(dpos).max() > 0
    # palm roll/pitch within 0.02 rad each: the angle to the nominal palm is at most 0.02·√2
    q = torch.from_numpy(b.field("body_quat")[:, ids.palm_body].copy())
    rel = quat_mul_t(q, env.palm_quat0 * torch.tensor([1.0, -1, -1, -1], dtype=torch.float64))
    ang = 2 * torch.arccos(rel[:, 0].abs().clamp(max=1.0))
    assert torch.all(ang <= 0.02 * math.sqrt(2) + 1e-9)


def test_reset_pose_noise_and_pivot():
    """A fresh reset (no settle): targets within the DOF noise of the grasp's, the peg tilted
    about the grasp pivot (the pivot is where the palm holds it), the tilt within the table's."""
    env = tasks.make("insertion", 6, "cop", 5, shape="all", reset_settle_s=0.0)
    k = env.shape_index
    dt = env.targets - env.g_targets[k].clamp(env.q_lower, env.q_upper)
    assert float(dt.abs().max()) <= 0.05 + 1e-9
    q = env.peg_quat()
    c = env.peg_pos() + quat_rotate_t(q, env.pivot_p)
    held_at = env.palm_pos + quat_rotate_t(env.palm_quat, env.hold_b)
    assert float((c - held_at).norm(dim=-1).max()) < 1e-9
    stored_tilt = peg_tilt(quat_mul_t(env.palm_quat, env.g_quat_b[k]))
    assert torch.all(peg_tilt(q) <= stored_tilt + 0.2 * math.sqrt(2) + 0.02 * math.sqrt(2) + 1e-9)
    assert not bool(env.dropped().any())


def test_reset_settle_keeps_the_grasp(env):
    """After the 0.2 s reset settle under Table 7's noise the pads still hold the peg within a
    few mm of the grasp pivot."""
    env._reset_idx(torch.arange(env.num_envs))
    q = env.peg_quat()
    c = env.peg_pos() + quat_rotate_t(q, env.pivot_p)
    held_at = env.palm_pos + quat_rotate_t(env.palm_quat, env.hold_b)
    assert float((c - held_at).norm(dim=-1).max()) < 0.006
    assert bool(env.held().all())


def test_reward_terms_by_hand():
    # the printed goal term (the held gate is tested by test_goal_reached_without_the_hand_is_no_success)
    e = tasks.make("insertion", 2, "cop", 0, shape="square", randomize=False, goal_needs_hold=False)
    b = e.backend
    qa = e.qa
    # env 0: 10 mm above the goal, tilted 0.3 rad about x, joint 5 off by 0.1 rad, fingers open;
    # env 1: exactly at the goal, upright, at the default pose
    q0 = e.q_default.clone()
    q0[0, 5] += 0.1
    b.qpos[:, e.qpos_ids] = q0
    b.qvel[:] = 0
    b.qpos[0, qa:qa + 3] = e.hole_pos[0] + torch.tensor([0.0, 0.0, 0.01], dtype=torch.float64)
    b.qpos[0, qa + 3:qa + 7] = rpy_quat_t(*(torch.tensor([v], dtype=torch.float64) for v in (0.3, 0.0, 0.0)))[0]
    b.qpos[1, qa:qa + 3] = e.hole_pos[1]
    b.qpos[1, qa + 3:qa + 7] = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=torch.float64)
    b.forward()
    e._refresh_contact()
    e.reached_once[:] = False
    e.update_episode_state()
    terms = {t.name: t for t in e.reward_terms()}
    np.testing.assert_allclose(terms["goal_distance"].value, [math.exp(-0.5 * (0.01 / 0.015)), 1.0], atol=1e-9)
    np.testing.assert_allclose(terms["goal_reached"].value, [0.0, 1.0])
    # success = reached while held (>= 2 tip pads touching)
    assert e.success().tolist() == [False, bool(e.held()[1])]
    np.testing.assert_allclose(terms["rotation_deviation"].value, [1 - math.exp(-0.5 * (0.3 / 0.6) ** 2), 0.0],
                               atol=1e-9)
    np.testing.assert_allclose(terms["hand_pose_deviation"].value, [1 - math.exp(-0.5 * (0.1 / 0.2) ** 2), 0.0],
                               atol=1e-9)
    # good contact: count from the raw sensordata (world-frame netforce of every observed module)
    sd = b.read("sensordata").numpy()
    count = []
    for i in range(2):
        n = 0
        for mod in e.simcop.modules:
            adr = e.model.sensor_adr[e.model.sensor(f"contact/{mod}").id]
            n += int(sd[i, adr] > 0 and np.linalg.norm(sd[i, adr + 1:adr + 4]) >= 1.0)
        count.append(n)
    np.testing.assert_allclose(terms["good_contact"].value, count)
    weights = {t.name: t.weight for t in terms.values()}
    assert weights == {"goal_distance": 1.0, "goal_reached": 400.0, "good_contact": 0.25,
                       "rotation_deviation": -1.0, "hand_pose_deviation": -1.0,
                       "yaw_alignment": 0.0, "lost_grasp": 0.0}
    # reading the terms changes nothing; the goal-reached reward is given once per episode
    assert torch.equal({t.name: t for t in e.reward_terms()}["goal_reached"].value, terms["goal_reached"].value)
    e.update_episode_state()
    again = {t.name: t for t in e.reward_terms()}
    np.testing.assert_allclose(again["goal_reached"].value, [0.0, 0.0])


def test_zero_action_keeps_the_grasp(env):
    """Randomized resets (Table 7), zero actions for 1 s: no peg is dropped and each stays
    within a few mm of where the palm held it."""
    env._reset_idx(torch.arange(env.num_envs))
    c0 = env.peg_pos() + quat_rotate_t(env.peg_quat(), env.pivot_p) - env.palm_pos
    for _ in range(20):
        _, _, dones, extras = env.step(torch.zeros(env.num_envs, 16))
        assert not bool(dones.any())
    c1 = env.peg_pos() + quat_rotate_t(env.peg_quat(), env.pivot_p) - env.palm_pos
    assert float((c1 - c0).norm(dim=-1).max()) < 0.01
    assert extras["log"]["/diverged_total"] == 0


def test_ood_starts_higher():
    kw = dict(shape="hexagon", randomize=False)
    nom = tasks.make("insertion", 1, "base", 0, **kw)
    ood = tasks.make("insertion", 1, "base", 0, init="ood", **kw)
    dz = float(ood.peg_pos()[0, 2] - nom.peg_pos()[0, 2])
    assert dz == pytest.approx(ood.cfg.ood_shift, abs=1e-3)  # up the (nearly vertical) axis
    assert float(ood.goal_vector()[0].norm()) > float(nom.goal_vector()[0].norm()) + 0.009


def test_taxel_mask_variant():
    e = tasks.make("insertion", 2, "cop", 1, shape="triangle", taxel_mask=0.4)
    assert e.cfg.observation.taxel_mask == 0.4
    obs, *_ = e.step(torch.zeros(2, 16))
    assert torch.isfinite(obs["actor"]).all()


def test_eval_cap_is_its_own_field():
    cfg = tasks.make_config("insertion", 2)
    assert (cfg.episode_s, cfg.eval_cap_s) == (10.0, 30.0)  # training episode, evaluation cap
    with pytest.raises(ValueError, match="InsertionConfig eval_cap_s: expected a positive duration"):
        tasks.make_config("insertion", 2, eval_cap_s=0.0)
    with pytest.raises(ValueError, match="eval_cap_s"):
        tasks.make_config("insertion", 2, eval_cap_s=-5.0)


def _round_trip_ref(pipe, force, point, active, fraction=None):
    """The CoP after ``cop_to_taxels`` → (``mask_taxels(·, fraction)``) → ``taxels_to_cop``,
    normal-only, zero where inactive: what the pipeline should feed every representation."""
    from copskin.tactile.cop import CoPResult
    from copskin.tactile.representations import mask_taxels

    taxels = pipe.cop_model.cop_to_taxels(force, point)
    if fraction is not None:
        taxels = [mask_taxels(t, fraction, torch.Generator().manual_seed(0))[0] for t in taxels]
    cop = pipe.cop_model.taxels_to_cop(taxels)
    on = cop.active.unsqueeze(-1)
    return CoPResult(force=torch.where(on, cop.normal_force(), 0.0), point=torch.where(on, cop.point, 0.0),
                     normal=torch.zeros_like(cop.point), active=cop.active), taxels


def test_round_trip_is_the_masked_path_without_the_mask():
    """Same state, noise off: ``round_trip=True`` (no mask) moves the cop encoding by the
    estimator's round-trip bias only — it equals cop_to_taxels → taxels_to_cop of the direct
    CoP, and a mask that drops no taxel gives the same numbers, for every representation."""
    import dataclasses

    from copskin.tactile.representations import REPRESENTATIONS, encode
    from copskin.tasks.observations import ObservationPipeline

    kw = dict(shape="square", randomize=False)
    direct = tasks.make("insertion", 1, "cop", 0, **kw)
    rt = tasks.make("insertion", 1, "cop", 0, round_trip=True, **kw)
    assert rt.cfg.observation.round_trip and rt.cfg.observation.taxel_mask == 0.0
    a, b = direct.get_observations()["actor"][0], rt.get_observations()["actor"][0]
    assert torch.equal(a[:32], b[:32])  # joints and previous actions untouched
    p = direct.obs_pipe
    force, point, active = p.f_buf.get(), p.p_buf.get(), p.a_buf.get() > 0.5
    assert active.tolist() == [[True, True, False, True]]  # ring tip off the peg
    ref, taxels = _round_trip_ref(p, force, point, active)
    assert torch.allclose(b[32:], encode("cop", ref)[0].float(), atol=1e-6)
    assert torch.equal(ref.active, active)
    # the bias: the point moves < 1 mm, the normal force changes (edge contacts), no contact appears
    dp = (ref.point - point).norm(dim=-1)[active]
    assert float(dp.max()) < 1e-3 and float(dp.max()) > 1e-6
    assert float((ref.force - force).norm(dim=-1)[active].max()) > 0.05
    assert float(b[32:].reshape(4, 6)[2].abs().max()) == 0.0
    # a mask with fraction 0 (mask_taxels keeps every taxel) is the same round trip
    ref0, taxels0 = _round_trip_ref(p, force, point, active, fraction=0.0)
    assert all(torch.equal(t, t0) for t, t0 in zip(taxels, taxels0))
    assert torch.equal(ref0.force, ref.force) and torch.equal(ref0.point, ref.point)
    # every representation, from the same signals: round_trip = encode(round-tripped CoP); a mask
    # too small to drop a taxel (round(1e-6 · N) = 0) runs the mask path and gives the same numbers;
    # `taxel` is cop_to_taxels of the CoP either way (its round trip stops at the taxels)
    ids = torch.tensor([0])
    for rep in REPRESENTATIONS:
        enc = {}
        for name, extra in (("direct", {}), ("rt", {"round_trip": True}), ("mask0", {"taxel_mask": 1e-6})):
            ocfg = dataclasses.replace(direct.cfg.observation, representation=rep, contact_delay=(0.0, 0.0),
                                       joint_delay=0.0, **extra)
            pipe = ObservationPipeline(ocfg, 1, direct.control_dt, torch.Generator().manual_seed(0))
            pipe.reset(ids, p.q_buf.get(), force, point, active)
            enc[name] = pipe.contact_encoding()
        assert torch.equal(enc["rt"], enc["mask0"]), rep
        if rep == "taxel":
            assert torch.equal(enc["rt"], enc["direct"])
            assert torch.allclose(enc["rt"], torch.cat([t.flatten(-2) for t in taxels], -1))
        elif rep == "base":
            assert enc["rt"].shape == (1, 0)
        else:
            assert torch.allclose(enc["rt"], encode(rep, ref)), rep
            assert torch.allclose(enc["direct"], encode(rep, dataclasses.replace(ref, force=force, point=point,
                                                                                  active=active))), rep
            if rep in ("cop", "vec", "pos"):
                assert not torch.allclose(enc["rt"], enc["direct"]), rep


def test_seed_reproducible():
    a = tasks.make("insertion", 2, "cop", 3, shape="ellipse")
    b = tasks.make("insertion", 2, "cop", 3, shape="ellipse")
    act = torch.linspace(-1, 1, 32).reshape(2, 16)
    for _ in range(2):
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
    assert torch.equal(oa["critic"], ob["critic"]) and torch.equal(ra, rb)


def test_bad_options():
    with pytest.raises(ValueError, match="shape"):
        tasks.make_config("insertion", 2, shape="star")
    with pytest.raises(ValueError, match="init"):
        tasks.make_config("insertion", 2, init="far")


def test_ood_start_is_held():
    e = tasks.make("insertion", 6, "cop", 2, shape="all", init="ood")
    c0 = e.peg_pos() + quat_rotate_t(e.peg_quat(), e.pivot_p) - e.palm_pos
    for _ in range(10):
        _, _, dones, _ = e.step(torch.zeros(6, 16))
        assert not bool(dones.any())
    c1 = e.peg_pos() + quat_rotate_t(e.peg_quat(), e.pivot_p) - e.palm_pos
    assert float((c1 - c0).norm(dim=-1).max()) < 0.01
    # the head starts about ood_shift higher above the floor than a nominal start
    assert float(-e.goal_vector()[:, 2].min()) > S.HOLE_DEPTH + 0.008 + 0.005


def test_config_yaml_round_trip(tmp_path):
    from copskin.tasks.insertion import InsertionConfig

    cfg = tasks.make_config("insertion", 8, "vec", 4, shape="ellipse", init="ood", taxel_mask=0.4)
    path = cfg.save(tmp_path / "insertion.yaml")
    back = InsertionConfig.load(path)
    assert back == cfg
    assert back.action.scale == 0.03 and (back.kp, back.kv) == (3.0, 0.1)


def test_taxel_mask_reaches_every_representation():
    """Same state, noise off: masking 40 % of the raw taxels changes the cop encoding of the
    touching fingertips; masking all of them leaves no contact at all."""
    kw = dict(shape="square", randomize=False)
    obs = {f: tasks.make("insertion", 1, "cop", 0, taxel_mask=f, **kw).get_observations()["actor"][0]
           for f in (0.0, 0.4, 1.0)}
    assert torch.equal(obs[0.0][:32], obs[0.4][:32])  # joints and previous actions
    assert obs[0.0][32:].abs().sum() > 0
    assert not torch.allclose(obs[0.0][32:], obs[0.4][32:])
    assert float(obs[1.0][32:].abs().max()) == 0.0


@pytest.mark.slow
def test_random_actions_do_not_diverge():
    """Random actions drop pegs and reset often; no simulation diverges (the issue's check at
    64 × 1000 was run by hand, see docs/insertion.md; this is a shorter version)."""
    e = tasks.make("insertion", 16, "cop", 0, shape="all", nthread=2)
    g = torch.Generator().manual_seed(0)
    ended = 0
    for _ in range(200):
        _, _, dones, _ = e.step(torch.rand(16, 16, generator=g) * 2 - 1)
        ended += int(dones.sum())
    assert e.diverged_total == 0
    assert ended > 0  # resets were exercised


@pytest.mark.parametrize("needs_hold", [True, False])
def test_goal_reached_without_the_hand_is_no_success(needs_hold):
    """The peg dropped into the hole with the fingers open: no success; the goal-reached
    reward is paid only with the printed term (``goal_needs_hold=false``)."""
    e = tasks.make("insertion", 1, "cop", 0, shape="circle", randomize=False, goal_needs_hold=needs_hold)
    b = e.backend
    b.qpos[0, e.qpos_ids] = e.q_lower.clamp(min=-0.1)  # fingers extended, away from the peg
    b.qpos[0, e.qpos_ids[12]] = e.q_lower[12]
    b.qvel[:] = 0
    b.qpos[0, e.qa:e.qa + 3] = e.hole_pos[0]
    b.qpos[0, e.qa + 3:e.qa + 7] = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=torch.float64)
    b.forward()
    e._refresh_contact()
    e.reached_once[:] = False
    e.update_episode_state()
    terms = {t.name: t for t in e.reward_terms()}
    assert float(terms["goal_reached"].value[0]) == (0.0 if needs_hold else 1.0)
    assert bool(e.goal_reached()[0])
    assert not bool(e.held()[0]) and not bool(e.success()[0])


def test_yaw_error_wraps_to_the_symmetry_of_each_shape():
    """The teacher's yaw error: a peg turned by k·P + δ (P its symmetry period) is δ off its
    hole; the circle is never off."""
    import math

    from copskin.tasks import shapes as S

    for shape in S.SHAPES:
        P = S.SYMMETRY[shape]
        for yaw, want in ((0.3, 0.3), (-0.2, -0.2)):
            full = yaw + (2 * P if P > 0 else 1.0)
            wrapped = math.remainder(full, 2 * math.pi)
            e = tasks.make("insertion", 1, "cop", 0, shape=shape, randomize=False, peg_yaw=(wrapped, wrapped))
            e.reset()
            got = float(e.yaw_error()[0])
            assert abs(got - (want if P > 0 else 0.0)) < 0.02, (shape, yaw, got)
            assert e.teacher_state().shape == (1, 24)


def test_a_released_peg_ends_the_episode_without_the_goal_bonus():
    """Opening the thumb lets the aligned peg fall: held by < 2 tips, the episode ends within
    release_s of the release (plus the fall), unsuccessful, and the goal bonus is never paid;
    with the printed term (goal_needs_hold=false) the same fall would be paid if it reached."""
    from copskin.robot.hand_data import JOINT_NAMES

    # the plain hole: in the lead-in's funnel the falling peg can lean on two fingertips (held)
    e = tasks.make("insertion", 1, "cop", 0, shape="circle", randomize=False, lead_in=0.0)
    e.reset()
    a = torch.zeros(1, 16)
    a[0, JOINT_NAMES.index("thumb_0")] = -1.0
    bonus, ended_at = 0.0, None
    for t in range(60):
        _, _, dones, _ = e.step(a)
        bonus += float(e.first_reached.double().sum()) if not bool(dones[0]) else 0.0
        if bool(dones[0]):
            ended_at = t
            break
    assert ended_at is not None and ended_at < 40, ended_at
    assert not bool(e.last_success[0])
    assert bonus == 0.0


def test_yaw_alignment_is_off_by_default_and_peaks_when_aligned():
    """The teacher's shaping row: weight 0 unless a run sets it; its term is 1 for an aligned
    peg and exp(−0.5 (e / 0.2)²) for one turned by e."""
    import math

    for yaw, want in ((0.0, 1.0), (0.3, math.exp(-0.5 * (0.3 / 0.2) ** 2))):
        e = tasks.make("insertion", 1, "cop", 0, shape="square", randomize=False, peg_yaw=(yaw, yaw),
                       **{"rewards.yaw_alignment.weight": 1.0})
        e.reset()
        terms = {t.name: t for t in e.reward_terms()}
        got = float(terms["yaw_alignment"].value[0])
        assert abs(got - math.exp(-0.5 * (float(e.yaw_error()[0]) / 0.2) ** 2)) < 1e-9
        assert abs(got - want) < 0.05, (yaw, got, want)
        assert terms["yaw_alignment"].weight == 1.0
    assert tasks.make_config("insertion", 1).rewards.yaw_alignment.weight == 0.0


def test_lost_grasp_is_paid_once_on_the_step_the_peg_is_lost():
    """The teacher's penalty row (off by default): with weight w the same release (thumb
    opened) earns the same rewards as with w = 0 on every step but the one that ends the
    episode, where it differs by w times the task's reward scale."""
    from copskin.robot.hand_data import JOINT_NAMES

    rewards = []
    for w in (0.0, -10.0):
        e = tasks.make("insertion", 1, "cop", 0, shape="circle", randomize=False, lead_in=0.0,
                       **{"rewards.lost_grasp.weight": w})
        e.reset()
        a = torch.zeros(1, 16)
        a[0, JOINT_NAMES.index("thumb_0")] = -1.0
        r = []
        for _ in range(60):
            _, rew, dones, _ = e.step(a)
            r.append(float(rew[0]))
            if bool(dones[0]):
                break
        rewards.append(r)
    assert tasks.make_config("insertion", 1).rewards.lost_grasp.weight == 0.0
    r0, r1 = rewards
    assert len(r0) == len(r1) < 60
    np.testing.assert_allclose(r1[:-1], r0[:-1], rtol=0, atol=1e-4)
    scale = e.control_dt if e.cfg.reward_dt else 1.0
    assert abs((r1[-1] - r0[-1]) - (-10.0 * scale)) < 1e-4 * max(1.0, abs(r0[-1]))
