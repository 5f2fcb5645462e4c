"""A small real task for testing the shared pipeline: a ball dropped onto the palm-up hand.

It implements the six hooks of :class:`copskin.tasks.base.Task` the way a real task does
(scene, subset reset with randomization, privileged terms, weighted reward terms,
termination), with MuJoCo physics, so the tests exercise the contract end to end.
"""

import math
from dataclasses import dataclass, field

import pytest
import torch

from copskin.tasks.base import RewardTerm, Task
from copskin.tasks.config import TaskConfig
from copskin.tasks.observations import ObsConfig

torch.set_num_threads(1)

PALM_UP = (math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0)  # hand +x (palm normal) -> world +z
BASE = (0.0, 0.0, 0.3)
BALL_R = 0.02
PALM = ("palm_1", "palm_2", "palm_3")


@dataclass
class DropConfig(TaskConfig):
    episode_s: float = 2.0
    drop_height: float = 0.03  # m above the palm surface
    ball_mass: tuple[float, float] = (0.02, 0.04)
    observation: ObsConfig = field(default_factory=lambda: ObsConfig(modules=PALM))


class DropTask(Task):
    name = "drop"
    Config = DropConfig

    def build_scene(self):
        import mujoco

        spec = self.hand_spec(base_pos=BASE, base_quat=PALM_UP, sense="ball")
        ball = spec.worldbody.add_body(name="ball", pos=[0.0475, 0.0, BASE[2] + 0.0111 + BALL_R + 0.03])
        ball.add_freejoint(name="ball")
        ball.add_geom(name="ball", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[BALL_R, 0, 0], mass=0.03)
        return spec

    def setup(self):
        m = self.model
        self.ball_body = m.body("ball").id
        self.ball_q = int(m.jnt_qposadr[m.joint("ball").id])
        self.ball_v = int(m.jnt_dofadr[m.joint("ball").id])
        self.palm_z = BASE[2] + 0.0111
        self.q_default = torch.zeros(16, dtype=torch.float64)
        self.q_default[12] = 0.3  # thumb_0 lower limit is 0.263

    def reset_envs(self, ids):
        n = len(ids)
        q = self.backend.qpos
        q[ids.unsqueeze(1), self.qpos_ids.unsqueeze(0)] = self.q_default
        q[ids, self.ball_q + 2] = self.palm_z + BALL_R + self.cfg.drop_height + self.uniform(n, 0.0, 0.01)
        if self.cfg.randomize:
            self.backend.set_field("body_mass", self.uniform(n, *self.cfg.ball_mass), ids=ids, index=self.ball_body)
        return self.q_default.expand(n, 16).clone()

    def ball_pos(self):
        return self.backend.qpos[:, self.ball_q:self.ball_q + 3]

    def privileged(self):
        return torch.cat([self.ball_pos(), self.backend.qvel[:, self.ball_v:self.ball_v + 3]], -1)

    def privileged_layout(self):
        return ["ball/px", "ball/py", "ball/pz", "ball/vx", "ball/vy", "ball/vz"]

    def reward_terms(self):
        height = self.ball_pos()[:, 2] - self.palm_z
        speed = self.joint_vel().norm(dim=-1)
        return [RewardTerm("ball_height", 1.0, height), RewardTerm("joint_speed", -0.1, speed)]

    def terminated(self):
        return self.ball_pos()[:, 2] < self.palm_z - 0.05


@pytest.fixture()
def drop_task():
    def make(**kw):
        kw.setdefault("num_envs", 4)
        return DropTask(DropConfig(**kw))
    return make
