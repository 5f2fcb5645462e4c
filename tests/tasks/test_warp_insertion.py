"""The insertion task on backend="warp" (MuJoCo Warp on Warp's CPU device, seen through the host
mirror) against backend="batch" (C MuJoCo, float64).

MuJoCo Warp cannot switch collision bits per world, so there the shapes a world does not use
are parked out of reach (``select_shapes(park=True)``: heads 100 m up the peg's axis, walls
1000 m below the hole) and the fixed bodies' geoms follow their per-world poses
(``WarpBackend._place_static_geoms``: the hole under each shape's grasp, the randomized palm).
Checked here, three worlds with three shapes (circle, diamond, ellipse) and the task's full
randomization: the per-world fields reach the device, the unused heads and walls are parked
and make no contact in any world, the same contact pairs at the same state, and the held peg,
hand, contact forces and CoP of both backends over the same scripted controls; the slow test
carries the pegs into their holes (head–wall and head–floor contacts). Skipped where
mujoco_warp is not installed (``copskin[warp]``)."""

import os

import numpy as np
import pytest
import torch

pytest.importorskip("mujoco_warp", reason="MuJoCo Warp not installed: pip install 'copskin[warp]'")

from copskin import tasks  # noqa: E402
from copskin.tasks import insertion_scene as IS  # noqa: E402
from copskin.tasks.insertion_script import run_scripted  # noqa: E402

torch.set_num_threads(1)
DEV = os.environ.get("COPSKIN_TEST_WARP_DEVICE", "cpu")  # a GPU session sets cuda (docs/gpu.md)
N = 3  # shape="all": circle, diamond, ellipse


@pytest.fixture(scope="module")
def envs():
    kw = dict(num_envs=N, obs="cop", seed=0)
    return tasks.make("insertion", **kw), tasks.make("insertion", backend="warp", warp_device=DEV, **kw)


def _unused(env, i: int) -> set[int]:
    """Head and wall geoms of the shapes world ``i`` does not use."""
    ids = env.ids
    return {int(g) for s in ids.shapes if s != env.shape_names[i]
            for g in np.concatenate([[ids.head_geoms[s]], ids.wall_geoms[s]])}


def _warp_contacts(env) -> list[list[tuple]]:
    """Per world, MuJoCo Warp's contacts as ``(geom1, geom2, pos (3,))``, pairs sorted."""
    d = env.backend.dev.d
    n = int(d.nacon.numpy()[0])
    world, geom, pos = d.contact.worldid.numpy()[:n], d.contact.geom.numpy()[:n], d.contact.pos.numpy()[:n]
    return [[(*sorted(map(int, geom[k])), pos[k]) for k in np.nonzero(world == i)[0]] for i in range(env.num_envs)]


def _batch_contacts(env) -> list[list[tuple]]:
    out = []
    for i in range(env.num_envs):
        _, d = env.backend.get_data(i)
        out.append([(*sorted((int(c.geom1), int(c.geom2))), c.pos.copy()) for c in d.contact[:d.ncon]])
    return out


def _copy_state(eb, ew) -> None:
    """Put the batch worlds' physics state into the warp worlds (the tasks' own buffers already
    agree: same seed, same draws), so that what follows compares steps, not the reset settle."""
    for k in ("qpos", "qvel", "ctrl"):
        getattr(ew.backend, k)[:] = getattr(eb.backend, k)
    ew.backend.forward()


def _assert_unused_make_no_contact(env) -> int:
    """No contact of world i involves a head or wall of another shape; returns the contact count."""
    cs = _warp_contacts(env)
    for i, c in enumerate(cs):
        bad = [(g1, g2) for g1, g2, _ in c if {g1, g2} & _unused(env, i)]
        assert not bad, f"world {i} ({env.shape_names[i]}): contacts with unused shapes' geoms {bad}"
    return sum(map(len, cs))


def test_per_world_shapes_are_parked_on_warp(envs):
    eb, ew = envs
    ids, dev = ew.ids, ew.backend.dev
    assert ew.shape_names == eb.shape_names == ["circle", "diamond", "ellipse"]
    # insertion's capacities (MuJoCo Warp's guess, 48 per world, overflows with a peg in its hole)
    assert (dev.d.naconmax, dev.d.njmax) == (128 * N, 256)
    # the per-world randomization and the holes' places reached the device
    for name, body in (("body_mass", ids.peg_body), ("body_pos", ids.hole_body), ("body_pos", ids.palm_body)):
        ref = np.asarray(eb.backend.field(name)[:, body])
        got = dev.field(name)[:, body].double().cpu().numpy()
        assert np.ptp(ref, axis=0).max() > 1e-4 and np.abs(got - ref).max() < 1e-6, name
    # the unused heads are 100 m from their peg, the unused walls 1000 m below their hole; on
    # the batch backend they keep their place and lose their collision bits instead
    gx = dev.d.geom_xpos.numpy()
    ct = eb.backend.field("geom_contype")
    for i, s in enumerate(ew.shape_names):
        peg, hole = ew.peg_pos()[i].numpy(), ew.hole_pos[i].numpy()
        for t in ids.shapes:
            h, w = ids.head_geoms[t], ids.wall_geoms[t]
            dh, dw = np.linalg.norm(gx[i, h] - peg), np.linalg.norm(gx[i, w] - hole, axis=-1)
            if t == s:
                assert dh < 0.05 and dw.max() < 0.05 and ct[i, h] != 0
            else:
                assert abs(dh - IS.PARK_HEAD) < 0.05 and (abs(dw - IS.PARK_WALL) < 0.05).all() and ct[i, h] == 0
    # the fixed hole's walls are where its per-world frame is (the static-geom placement)
    for i, s in enumerate(ew.shape_names):
        _, d = eb.backend.get_data(i)
        w = ids.wall_geoms[s]
        assert np.abs(gx[i, w] - d.geom_xpos[w]).max() < 1e-6
    assert _assert_unused_make_no_contact(ew) > 0


def test_reset_and_contacts_match_batch(envs):
    """The 0.2 s reset settle (a friction-held peg, float32 against float64), then, at the same
    state, the same contact pairs in every world at the same points."""
    eb, ew = envs
    hq, pq = ew.ids.hand_qpos, ew.ids.peg_qpos
    qb, qw = eb.backend.qpos, ew.backend.qpos
    # measured: hand 4.1e-4 rad, peg 4.7e-5 m, quaternion 1.2e-3 (the peg's spin about its
    # handle, held by friction only)
    assert float((qb[:, hq] - qw[:, hq]).abs().max()) < 2e-3
    assert float((qb[:, pq:pq + 3] - qw[:, pq:pq + 3]).abs().max()) < 2e-4
    assert float((qb[:, pq + 3:pq + 7] - qw[:, pq + 3:pq + 7]).abs().max()) < 5e-3
    _copy_state(eb, ew)
    cb, cw = _batch_contacts(eb), _warp_contacts(ew)
    for i in range(N):
        assert sorted(c[:2] for c in cb[i]) == sorted(c[:2] for c in cw[i]), f"world {i}"
        # each C contact has a Warp contact of the same pair at the same point (measured 3.1e-5 m:
        # box–cylinder contact points of the two narrow phases)
        for g1, g2, p in cb[i]:
            assert min(np.abs(q - p).max() for h1, h2, q in cw[i] if (h1, h2) == (g1, g2)) < 1e-4
    assert min(map(len, cb)) >= 6  # the grasps really touch: fingertips on the handle


def _scripted(t: int) -> torch.Tensor:
    """The same open-loop controls for both backends: a sinusoid per joint (actions in [−0.5, 0.5])."""
    return (0.5 * torch.sin(0.4 * t + torch.arange(16, dtype=torch.float64))).float().expand(N, 16)


def test_held_peg_matches_batch(envs):
    """From the same state, 10 control steps (0.5 s) of the same scripted joint motion: the hand,
    the held peg, the fingertip contact forces and CoP of both backends."""
    eb, ew = envs
    _copy_state(eb, ew)
    hq = ew.ids.hand_qpos
    worst = dict(hand=0.0, peg=0.0, quat=0.0, force=0.0, cop=0.0)
    for t in range(10):
        a = _scripted(t)
        _, rb, db, _ = eb.step(a)
        _, rw, dw, _ = ew.step(a)
        assert not db.any() and not dw.any()
        worst["hand"] = max(worst["hand"], float((eb.backend.qpos[:, hq] - ew.backend.qpos[:, hq]).abs().max()))
        worst["peg"] = max(worst["peg"], float((eb.peg_pos() - ew.peg_pos()).abs().max()))
        worst["quat"] = max(worst["quat"], float((eb.peg_quat() - ew.peg_quat()).abs().max()))
        worst["force"] = max(worst["force"], float((eb.contact.force - ew.contact.force).abs().max()))
        both = (eb.contact.active & ew.contact.active).unsqueeze(-1)
        worst["cop"] = max(worst["cop"], float(((eb.contact.point - ew.contact.point) * both).abs().max()))
        _assert_unused_make_no_contact(ew)
    assert int(eb.contact.active.sum()) >= 2 * N and float(eb.contact.force.norm(dim=-1).max()) > 1.0
    # measured (float32 against float64, a stiff friction grasp): hand 2.4e-3 rad, peg 2.3e-4 m,
    # quaternion 2.4e-3, force 0.12 N (of up to 2.7 N), CoP 3.4e-4 m
    assert worst["hand"] < 1e-2, worst
    assert worst["peg"] < 1e-3, worst
    assert worst["quat"] < 1e-2, worst
    assert worst["force"] < 0.4, worst
    assert worst["cop"] < 1.5e-3, worst


@pytest.mark.slow
def test_scripted_descent_matches_batch():
    """The pegs carried into their holes (``run_scripted``: the hand lowered at 1 cm/s on its
    lift, aligned pegs, no randomization): the head meets its own hole's lead-in, walls and
    floor on warp as on batch — the same successes at the same control step, the same peg
    path — and never another shape's. Without the parking (heads or walls left in
    place) or without the fixed hole's per-world placement the pegs stop on a rim or miss."""
    kw = dict(num_envs=N, obs="cop", seed=0, hand_lift=True, randomize=False, peg_yaw=(0.0, 0.0))
    eb = tasks.make("insertion", **kw)
    ew = tasks.make("insertion", backend="warp", warp_device=DEV, **kw)
    hole = {int(g) for s in ew.ids.shapes for g in ew.ids.wall_geoms[s]} | {ew.model.geom("hole/floor").id}
    heads = {int(g) for g in ew.ids.head_geoms.values()}
    trace = {"batch": [], "warp": []}
    touched = set()

    def rec_b(env, t):
        trace["batch"].append(env.peg_pos().clone())

    def rec_w(env, t):
        trace["warp"].append(env.peg_pos().clone())
        _assert_unused_make_no_contact(env)
        for i, c in enumerate(_warp_contacts(env)):
            touched.update(i for g1, g2, _ in c if {g1, g2} & heads and {g1, g2} & hole)

    rb = run_scripted(eb, seconds=3.0, speed=0.01, on_step=rec_b)
    rw = run_scripted(ew, seconds=3.0, speed=0.01, on_step=rec_w)
    assert bool(rb["success"].all()) and torch.equal(rb["success"], rw["success"])
    assert float((rb["time"] - rw["time"]).abs().max()) <= ew.control_dt + 1e-9, (rb["time"], rw["time"])
    assert touched  # a head met its walls or floor (measured: the circle's, the tightest fit; the
    # others end their episode at the goal, 3 mm above the floor, without touching)
    n = min(len(trace["batch"]), len(trace["warp"]))
    worst = max(float((a - b).abs().max()) for a, b in zip(trace["batch"][:n], trace["warp"][:n]))
    assert worst < 2e-4, worst  # m (measured: 2.4e-5; the same success times, 2.2 / 1.85 / 1.85 s)


def test_peg_in_its_hole_makes_the_same_contacts(envs):
    """Each world's peg put into its own hole (3 mm off the axis, 0.5 mm into the floor, tilted
    0.03 rad), at the same state on both backends: the same head–wall, head–lead-in and
    head–floor pairs, nothing with another shape's head or walls (an unparked head or wall, or
    walls left at the compiled hole, would show here)."""
    eb, ew = envs
    pq, m = eb.ids.peg_qpos, eb.model
    q = eb.backend.qpos
    q[:, pq:pq + 3] = eb.hole_pos + torch.tensor([0.003, 0.0, -0.0005], dtype=torch.float64)
    q[:, pq + 3:pq + 7] = torch.tensor([np.cos(0.015), np.sin(0.015), 0.0, 0.0], dtype=torch.float64)
    eb.backend.qvel[:] = 0.0
    eb.backend.forward()
    _copy_state(eb, ew)
    cb, cw = _batch_contacts(eb), _warp_contacts(ew)
    hole = {int(g) for s in ew.ids.shapes for g in ew.ids.wall_geoms[s]} | {m.geom("hole/floor").id}
    for i in range(N):
        hb = [c for c in cb[i] if {c[0], c[1]} & hole]
        hw = [c for c in cw[i] if {c[0], c[1]} & hole]
        # measured: 39 / 20 / 39 contacts with the hole on C MuJoCo, the same pairs on Warp (one
        # more point on one ellipse pair); a pair with one point has it at the same place
        # (1e-8 m); a face resting on a face (the head's bottom on the floor) gets up to four
        # points, which the two narrow phases pick among the face's corners differently
        assert len(hb) >= 10 and {c[:2] for c in hb} == {c[:2] for c in hw}, f"world {i}"
        assert abs(len(hb) - len(hw)) <= 2, (i, len(hb), len(hw))
        for pair in {c[:2] for c in hb}:
            pb, pw = [c[2] for c in hb if c[:2] == pair], [c[2] for c in hw if c[:2] == pair]
            if len(pb) == len(pw) == 1:
                assert np.abs(pb[0] - pw[0]).max() < 1e-5, (i, m.geom(pair[0]).name, m.geom(pair[1]).name)
    _assert_unused_make_no_contact(ew)
