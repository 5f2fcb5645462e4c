"""The hand model's kinematics, limits and masses against hardware.md, computed independently.

The forward kinematics below is written from the published numbers (literals, not the
package's tables) with plain rotation matrices, and compared with MuJoCo's site positions.
"""

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from copskin.robot import allegro  # noqa: E402
from copskin.robot.dynamics import HandDynamics, apply_to_batch  # noqa: E402

D = math.pi / 180


def Rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def Ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def Raxis(axis, a):
    x, y, z = axis
    return {(1, 0, 0): Rx(a), (-1, 0, 0): Rx(-a), (0, 1, 0): Ry(a), (0, 0, 1): Rz(a)}[(x, y, z)]


# hardware.md §1, right hand, v4; the skinned hand's j0→j1 is 0.0164 + 0.004
BASES = {
    "index": ((0, 0.0435, -0.001542), Rx(-5 * D)),
    "middle": ((0, 0, 0.0007), np.eye(3)),
    "ring": ((0, -0.0435, -0.001542), Rx(5 * D)),
    "thumb": ((-0.0182, 0.019333, -0.045987), Rz(-90 * D) @ Ry(-95 * D)),
}
OFFS = {f: [(0, 0, 0.0204), (0, 0, 0.054), (0, 0, 0.0384), (0, 0, 0.0267)] for f in ("index", "middle", "ring")}
OFFS["thumb"] = [(-0.027, 0.005, 0.0399), (0, 0, 0.0177), (0, 0, 0.0514), (0, 0, 0.0423)]
AXES = {f: [(0, 0, 1), (0, 1, 0), (0, 1, 0), (0, 1, 0)] for f in ("index", "middle", "ring")}
AXES["thumb"] = [(-1, 0, 0), (0, 0, 1), (0, 1, 0), (0, 1, 0)]
# module placements (link index, position, rotation) from hardware.md §2 (+ thumb tip x = −0.013)
PLACE = {}
for f in ("index", "middle", "ring"):
    PLACE[f"{f}_proximal_a"] = (f, 1, (0.0108, -0.012, 0.021), Ry(90 * D))
    PLACE[f"{f}_proximal_b"] = (f, 1, (0.0108, 0.012, 0.033), Rz(180 * D) @ Ry(-90 * D))
    PLACE[f"{f}_middle"] = (f, 2, (0.010, -0.012, 0.0445), Ry(90 * D))
    PLACE[f"{f}_tip"] = (f, 3, (-0.013, 0, 0.016), Rz(90 * D) @ Rx(90 * D))
PLACE["thumb_middle"] = ("thumb", 2, (0.011, -0.012, 0.023), Ry(90 * D))
PLACE["thumb_distal"] = ("thumb", 3, (0.011, -0.012, 0.021), Ry(90 * D))
PLACE["thumb_tip"] = ("thumb", 3, (-0.013, 0, 0.0315), Rz(90 * D) @ Rx(90 * D))
JOINTS = [f"{f}_{k}" for f in ("index", "middle", "ring", "thumb") for k in range(4)]


def fk(finger, q4):
    """Link frames (p, R) of links 0..3 and the fingertip centre, in the palm frame."""
    p, R = np.array(BASES[finger][0], float), BASES[finger][1]
    frames = []
    for k in range(4):
        R = R @ Raxis(AXES[finger][k], q4[k])
        frames.append((p.copy(), R.copy()))
        p = p + R @ np.array(OFFS[finger][k], float)
    return frames, p


@pytest.fixture(scope="module")
def model():
    return allegro.build_model(taxel_sites=False)


def _set(model, data, q):
    for j, v in zip(JOINTS, q):
        data.qpos[model.jnt_qposadr[model.joint(j).id]] = v
    mujoco.mj_kinematics(model, data)


def test_zero_pose_anchors(model):
    data = mujoco.MjData(model)
    _set(model, data, np.zeros(16))
    # bare-hand anchors plus the 4 mm skin raise along each finger
    idx = np.array([0, 0.0553, 0.1334]) + 0.004 * np.array([0, math.sin(5 * D), math.cos(5 * D)])
    assert np.linalg.norm(data.site("fingertip/index").xpos - idx) < 5e-4
    assert np.linalg.norm(data.site("fingertip/middle").xpos - np.array([0, 0, 0.1402])) < 5e-4


@pytest.mark.parametrize("seed", [None, 0, 1, 2, 3])
def test_fingertips_and_modules_match_fk(model, seed):
    data = mujoco.MjData(model)
    if seed is None:
        q = np.zeros(16)
    else:
        lo = model.jnt_range[[model.joint(j).id for j in JOINTS], 0]
        hi = model.jnt_range[[model.joint(j).id for j in JOINTS], 1]
        q = np.random.default_rng(seed).uniform(lo, hi)
    _set(model, data, q)
    worst = 0.0
    for i, f in enumerate(("index", "middle", "ring", "thumb")):
        frames, tip = fk(f, q[4 * i:4 * i + 4])
        worst = max(worst, np.linalg.norm(data.site(f"fingertip/{f}").xpos - tip))
        for k in range(4):
            p, R = frames[k]
            assert np.linalg.norm(data.body(f"{f}_link_{k}").xpos - p) < 1e-9
            assert np.abs(data.body(f"{f}_link_{k}").xmat.reshape(3, 3) - R).max() < 1e-9
    for m, (f, k, pos, Rm) in PLACE.items():
        p, R = fk(f, q[4 * ("index", "middle", "ring", "thumb").index(f):][:4])[0][k]
        site = data.site(f"module/{m}")
        worst = max(worst, np.linalg.norm(site.xpos - (p + R @ np.array(pos))))
        assert np.abs(site.xmat.reshape(3, 3) - R @ Rm).max() < 1e-9
    assert worst < 1e-3  # the bound; in fact ~1e-15
    assert worst < 1e-9


def test_palm_modules_face_out_of_the_palm(model):
    data = mujoco.MjData(model)
    _set(model, data, np.zeros(16))
    for j, pos in ((1, (0.014, -0.021, -0.0204)), (2, (0.014, 0.021, -0.0204)), (3, (0.014, -0.021, -0.0515))):
        s = data.site(f"module/palm_{j}")
        assert np.allclose(s.xpos, pos, atol=1e-12)
        assert np.allclose(s.xmat.reshape(3, 3)[:, 2], [1, 0, 0], atol=1e-12)  # module z = palm normal


def test_joint_limits_masses_and_caps(model):
    fingers = [(-0.47, 0.47), (-0.196, 1.61), (-0.174, 1.709), (-0.227, 1.618)]
    thumb = [(0.263, 1.396), (-0.105, 1.163), (-0.189, 1.644), (-0.162, 1.719)]
    for f in ("index", "middle", "ring", "thumb"):
        for k in range(4):
            j = model.joint(f"{f}_{k}")
            assert tuple(j.range) == pytest.approx((thumb if f == "thumb" else fingers)[k], abs=1e-12)
            assert model.jnt_limited[j.id] == 1
    masses = {"index": (0.0127, 0.0809, 0.0447, 0.0404), "thumb": (0.0176, 0.0127, 0.0457, 0.0753)}
    masses["middle"] = masses["ring"] = masses["index"]
    for f, ms in masses.items():
        for k, mk in enumerate(ms):
            assert model.body(f"{f}_link_{k}").mass[0] == pytest.approx(mk, abs=1e-12)
    assert model.body("palm").mass[0] == pytest.approx(0.4288, abs=1e-12)
    for m in allegro.module_names():
        assert model.body(f"pad/{m}").mass[0] == 0.0  # skin masses are in the links
    total = 0.4288 + 3 * (0.0127 + 0.0809 + 0.0447 + 0.0404) + 0.0176 + 0.0127 + 0.0457 + 0.0753
    assert model.body_subtreemass[model.body("palm").id] == pytest.approx(total, abs=1e-9)
    caps = [0.31, 0.56, 0.38, 0.24] * 3 + [0.44, 0.34, 0.23, 0.23]
    for j, c in zip(JOINTS, caps):
        a = model.actuator(j)
        assert tuple(a.forcerange) == pytest.approx((-c, c))
        assert a.gainprm[0] == pytest.approx(6.0) and tuple(a.biasprm[:3]) == pytest.approx((0, -6.0, -0.15))


def test_servo_stiffness_per_simulation():
    """Static servo error under a known joint torque is τ / kp, per simulation's kp."""
    import mujoco.batch

    m = allegro.build_model(taxel_sites=False, gravity=(0, 0, 0),
                            dynamics=HandDynamics(frictionloss=0.0, torque_limit=5.0))
    kp = np.array([2.0, 4.0, 8.0])
    b = mujoco.batch.Batch(m, 3, 1)
    apply_to_batch(b, m, kp=kp[:, None], kv=0.05)
    qpos, ctrl, qfrc = b.bind("qpos"), b.bind("ctrl"), b.bind("qfrc_applied")
    b.reset()
    jid = m.joint("index_1").id
    target = 0.5
    ctrl[:, m.actuator("index_1").id] = target
    qpos[:, m.jnt_qposadr[jid]] = target
    qfrc[:, m.jnt_dofadr[jid]] = 0.05  # N·m
    b.forward()
    b.step(nstep=600)
    err = qpos[:, m.jnt_qposadr[jid]] - target
    # coupling with the neighbouring joints (also held) is small at this pose
    assert err == pytest.approx(0.05 / kp, rel=0.05)
    with pytest.raises(ValueError, match="kp"):
        apply_to_batch(b, m, kp=np.ones((2, 16)))
    with pytest.raises(ValueError, match="unknown"):
        apply_to_batch(b, m, stiffness=1.0)


def test_default_servos_hold_a_pose_under_gravity():
    """With the paper's balancing gains (kp 6, kv 0.15) the hand settles near its targets."""
    from copskin.sim.probe import HOLD_POSE

    m = allegro.build_model(taxel_sites=False)
    d = mujoco.MjData(m)
    for j, q in zip(JOINTS, HOLD_POSE):
        d.qpos[m.jnt_qposadr[m.joint(j).id]] = q
        d.ctrl[m.actuator(j).id] = q
    for _ in range(400):  # 2 s
        mujoco.mj_step(m, d)
    q = np.array([d.qpos[m.jnt_qposadr[m.joint(j).id]] for j in JOINTS])
    assert np.isfinite(q).all()
    assert np.abs(q - HOLD_POSE).max() < 0.05  # gravity sag / kp, a few centiradians at most
    assert np.abs(d.qvel).max() < 1e-2


def test_dynamics_validation_names_the_argument():
    with pytest.raises(ValueError, match="kp"):
        HandDynamics(kp=[1.0, 2.0]).per_joint()
    with pytest.raises(ValueError, match="damping"):
        HandDynamics(damping=-0.1).per_joint()
    with pytest.raises(ValueError, match="torque_limit"):
        HandDynamics(torque_limit=0.0).per_joint()
    with pytest.raises(ValueError, match="base_quat"):
        allegro.build(base_quat=(0, 0, 0, 0))
