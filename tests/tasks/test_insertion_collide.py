"""The insertion task's collision scene (``InsertionConfig.collide``): ``"grasp"`` (default)
against ``"all"`` (the scene before it). The contacts that matter are those of the old scene
(peg pose and per-module contact forces of a held, shaken, dropped and scripted peg), the pairs
it drops are exactly the hand's with the table and the hole, and no hand geom can reach them."""

import itertools
import math

import mujoco
import numpy as np
import pytest
import torch

from copskin import tasks
from copskin.robot.hand_data import JOINT_NAMES
from copskin.tasks import shapes as S
from copskin.tasks import insertion_scene as IS
from copskin.tasks.insertion_script import run_scripted

torch.set_num_threads(1)

#: measured: the two scenes agree bit for bit (the same contacts, in the same order, with the
#: same impedances); the tolerance only allows for a different summation order in MuJoCo
TOL_POS, TOL_FORCE = 1e-9, 1e-7  # m, N


def _pair_envs(n=12, **kw):
    return {c: tasks.make("insertion", n, "cop", 0, shape="all", collide=c, **kw) for c in ("all", "grasp")}


def _assert_same(envs):
    a, g = envs["all"], envs["grasp"]
    assert float((a.peg_pos() - g.peg_pos()).abs().max()) <= TOL_POS
    assert float((a.peg_quat() - g.peg_quat()).abs().max()) <= TOL_POS
    assert float((a.contact.force_w - g.contact.force_w).abs().max()) <= TOL_FORCE
    assert torch.equal(a.contact.active, g.contact.active)


def test_held_shaken_and_dropped_pegs_match_the_old_scene():
    envs = _pair_envs()
    zero = torch.zeros(12, 16)
    gen = torch.Generator().manual_seed(1)
    dropped = torch.zeros(12, dtype=torch.bool)
    for t in range(50):
        # 1 s held with zero action, then 1.5 s of random actions: pegs tilt, slip and drop
        a = zero if t < 20 else torch.rand(12, 16, generator=gen) * 2 - 1
        outs = {c: e.step(a) for c, e in envs.items()}
        _assert_same(envs)
        assert torch.equal(outs["all"][1], outs["grasp"][1]) and torch.equal(outs["all"][2], outs["grasp"][2])
        dropped |= outs["all"][2].bool()
    assert bool(dropped.any())  # the random phase did end episodes (resets covered too)


def test_scripted_descent_matches_the_old_scene():
    envs = _pair_envs(6, hand_lift=True, randomize=False, peg_yaw=(0.0, 0.0))
    trace = {c: [] for c in envs}
    res = {}
    for c, e in envs.items():
        def rec(env, t, out=trace[c]):
            out.append((env.peg_pos().clone(), env.contact.force_w.clone()))
        res[c] = run_scripted(e, seconds=3.0, speed=0.01, on_step=rec)
    assert bool(res["grasp"]["success"].all())
    assert torch.equal(res["all"]["success"], res["grasp"]["success"])
    assert torch.allclose(res["all"]["time"], res["grasp"]["time"], atol=1e-12, equal_nan=True)
    assert len(trace["all"]) == len(trace["grasp"])
    for (pa, fa), (pg, fg) in zip(trace["all"], trace["grasp"]):
        assert float((pa - pg).abs().max()) <= TOL_POS
        assert float((fa - fg).abs().max()) <= TOL_FORCE


def _can_collide(m, g1, g2) -> bool:
    """MuJoCo's filters for a geom pair (no predefined pairs): different weld bodies, not both
    dof-less, not parent and child (weld level), not excluded, body and geom bitmasks."""
    b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
    w1, w2 = m.body_weldid[b1], m.body_weldid[b2]
    if w1 == w2 or (m.body_dofnum[w1] == 0 and m.body_dofnum[w2] == 0):
        return False
    p1, p2 = m.body_weldid[m.body_parentid[w1]], m.body_weldid[m.body_parentid[w2]]
    if w1 != 0 and w2 != 0 and (w1 == p2 or w2 == p1):
        return False
    sig = (min(b1, b2) << 16) + max(b1, b2)
    if sig in set(m.exclude_signature.tolist()):
        return False
    bits = lambda ct, ca, i, j: bool((ct[i] & ca[j]) or (ct[j] & ca[i]))  # noqa: E731
    return bits(m.body_contype, m.body_conaffinity, b1, b2) and bits(m.geom_contype, m.geom_conaffinity, g1, g2)


def _pairs(m) -> set:
    g = [i for i in range(m.ngeom) if m.geom_contype[i] or m.geom_conaffinity[i]]
    return {(m.geom(a).name, m.geom(b).name) for a, b in itertools.combinations(g, 2) if _can_collide(m, a, b)}


def test_the_dropped_pairs_are_exactly_hand_with_table_and_hole():
    envs = _pair_envs(6)
    a, g = envs["all"], envs["grasp"]
    hand = {a.model.geom(int(i)).name for i in a.hand_geoms}
    for i in range(6):
        old, new = _pairs(a.backend.batch.get_model(i)), _pairs(g.backend.batch.get_model(i))
        assert new <= old
        static = {"table", "hole/floor"} | set(S.hole_geom_names(a.shape_names[i], a.cfg.lead_in))
        intended = {p for p in old if (p[0] in hand and p[1] in static) or (p[1] in hand and p[0] in static)}
        assert old - new == intended
        moving = [n for n in hand if a.model.body_dofnum[a.model.body_weldid[a.model.geom(n).bodyid[0]]] > 0]
        assert len(intended) == len(moving) * len(static)  # every moving hand geom met every static one
        # hand–peg, hand–hand, peg–hole/table stay; the other shapes' heads and walls never collide
        assert any("peg/handle" in p and "pad/thumb_tip/0" in p for p in new)
        assert ("hole/floor", f"peg/head/{a.shape_names[i]}") in new
        others = [s for s in S.SHAPES if s != a.shape_names[i]]
        assert not any(x.startswith((f"hole/{s}/", f"peg/head/{s}")) for p in new for x in p for s in others)


def test_parked_wall_bodies_per_simulation():
    env = tasks.make("insertion", 6, "cop", 0, shape="all")
    ct, ca = env.backend.field("body_contype"), env.backend.field("body_conaffinity")
    for i in range(6):
        for s in S.SHAPES:
            b = env.ids.wall_bodies[s]
            assert b >= 0 and env.model.body_parentid[b] == env.ids.hole_body
            on = s == env.shape_names[i]
            assert (ct[i, b] != 0) == on and (ca[i, b] != 0) == on


def test_hand_keeps_static_pairs_when_it_can_reach_them():
    lift = tasks.make("insertion", 1, "cop", 0, shape="circle", hand_lift=True)  # the palm moves
    low = tasks.make("insertion", 1, "cop", 0, shape="circle", hand_pos=0.02)  # 2 cm lower: within reach
    for env in (lift, low):
        hand = env.hand_geoms.numpy()
        assert np.all(env.model.geom_conaffinity[hand] & 1)
        assert env.ids.wall_bodies["circle"] >= 0  # the walls are parked all the same
    with pytest.raises(ValueError, match="InsertionConfig collide"):
        tasks.make("insertion", 1, "cop", 0, shape="circle", collide="tips")


def test_no_hand_geom_reaches_the_hole():
    """HAND_DEPTH and HAND_RADIUS bound every hand geom's bounding box over sampled joint
    configurations (each joint uniform or at either limit, and every corner of the joint box),
    and the task's palm with its randomization leaves HAND_MARGIN above the rim."""
    env = tasks.make("insertion", 1, "cop", 0, shape="circle", collide="all")
    m = env.model
    d = mujoco.MjData(m)
    hand = env.hand_geoms.numpy()
    jid = [m.joint(j).id for j in JOINT_NAMES]
    qadr = m.jnt_qposadr[jid]
    lo, hi = m.jnt_range[jid].T
    palm = m.body("palm").id
    corners = np.array(list(itertools.product([-1.0, 1.0], repeat=3)))
    rng = np.random.default_rng(0)
    u = rng.uniform(size=(1500, 16))
    mode = rng.integers(0, 3, size=u.shape)
    u = np.where(mode == 1, 0.0, np.where(mode == 2, 1.0, u))
    box = np.array(list(itertools.product([0.0, 1.0], repeat=4)))  # joint-box corners, all fingers at once
    # and the deepest poses found by the grid + L-BFGS-B search (HAND_DEPTH's comment)
    best = {"index": (-0.097, 1.571, 0.0, 0.348), "thumb": (1.396, 0.834, 0.13, 0.275)}
    q = np.array([best["index"]] * 3 + [best["thumb"]]).ravel()
    u = np.concatenate([u, np.tile(box, (1, 4)), ((q - lo) / (hi - lo))[None]])
    deepest, farthest = 0.0, 0.0
    for x in u:
        d.qpos[qadr] = lo + x * (hi - lo)
        mujoco.mj_kinematics(m, d)
        for gi in hand:
            R = d.geom_xmat[gi].reshape(3, 3)
            p = d.geom_xpos[gi] + (m.geom_aabb[gi, :3] + corners * m.geom_aabb[gi, 3:]) @ R.T - d.xpos[palm]
            deepest = min(deepest, float(p[:, 2].min()))
            farthest = max(farthest, float(np.linalg.norm(p, axis=1).max()))
    assert -deepest <= IS.HAND_DEPTH and farthest <= IS.HAND_RADIUS
    assert -deepest > IS.HAND_DEPTH - 0.001  # and tight: the thumb's tip shield reaches 0.1635 m
    r = env.cfg.randomization
    assert IS.hand_clearance(env.scene_cfg, r.hand_pos, math.sqrt(2) * r.hand_tilt) >= IS.HAND_MARGIN


def test_parking_the_unused_shapes_gives_the_same_physics(monkeypatch):
    """``select_shapes(park=True)`` (what backend="warp" uses: MuJoCo Warp cannot switch
    collision bits per world) against the collision bits (``park=False``, the batch default),
    both on C MuJoCo: held, shaken and dropped pegs of all six shapes (pegs falling onto
    their holes, resets) give the same poses, contact forces, rewards and episode ends, so the
    parked heads and walls make no contact and the shape in play makes the same contacts."""
    import copskin.tasks.insertion as I

    filt = tasks.make("insertion", 6, "cop", 0, shape="all")
    monkeypatch.setattr(I, "select_shapes", lambda *a, **k: IS.select_shapes(*a, **{**k, "park": True}))
    park = tasks.make("insertion", 6, "cop", 0, shape="all")
    gp = park.backend.field("geom_pos")
    head = park.ids.head_geoms["square"]
    assert abs(gp[0, head, 2] - filt.model.geom_pos[head, 2] - IS.PARK_HEAD) < 1e-12  # world 0: circle
    assert (park.backend.field("geom_contype") == park.model.geom_contype).all()      # bits untouched
    hole = {int(g) for s in IS.S.SHAPES for g in park.ids.wall_geoms[s]} | {park.model.geom("hole/floor").id}
    heads = {int(g) for g in park.ids.head_geoms.values()}
    gen = torch.Generator().manual_seed(1)
    ended = torch.zeros(6, dtype=torch.bool)
    touched = set()  # worlds whose head touched its hole
    for t in range(40):
        a = torch.zeros(6, 16) if t < 10 else torch.rand(6, 16, generator=gen) * 2 - 1
        _, rf, df, _ = filt.step(a)
        _, rp, dp, _ = park.step(a)
        _assert_same({"all": filt, "grasp": park})
        assert torch.equal(df, dp) and float((rf - rp).abs().max()) <= 1e-6
        ended |= df.bool()
        for i in range(6):
            _, d = park.backend.get_data(i)
            pairs = [{int(c.geom1), int(c.geom2)} for c in d.contact[:d.ncon]]
            touched |= {i for p in pairs if p & heads and p & hole}
    assert bool(ended.any()) and len(touched) >= 3, touched
