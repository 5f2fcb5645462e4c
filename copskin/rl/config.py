"""Training configuration: the paper's PPO setup for rsl-rl-lib 5.x as dataclasses.

:class:`RunConfig` is everything a training run needs (task, representation, architecture,
seed, sizes, PPO and model settings, task overrides); it is saved as ``run.yaml`` next to the
run's outputs and :meth:`RunConfig.load` restores it exactly. :meth:`RunConfig.rsl_rl_dict`
turns it into the runner dict of rsl-rl 5.x::

    {num_steps_per_env, save_interval, obs_groups {"actor": [...], "critic": [...]},
     algorithm {class_name "PPO", ...}, actor {class_name "RNNModel" | "MLPModel", ...},
     critic {...}, logger "tensorboard", check_for_nan}

The paper's setup (App. E; ``paper_spec.md`` §F): asymmetric actor-critic, both one GRU layer
(256 units) followed by an MLP [256, 128] with ELU (``arch="gru"``), or the baseline MLP
[512, 256, 128] with ELU on N ∈ {3, 5, 10, 20} stacked observations (``arch="mlp"``,
``history=N``); online observation normalization of both inputs; adaptive learning rate from
5e-4 with target KL 0.016; 64 (insertion) / 16 (balancing) steps per environment per
iteration; 5 epochs × 4 mini-batches; γ 0.99, λ 0.95, clip 0.2, entropy coefficient 0.005.

Presets (:func:`preset`): ``gpu`` — 4096 environments (``paper_spec.md`` Decisions), GRU 256;
``cpu`` — 128 environments for a 2-core laptop with the paper's network sizes (GRU 256); the
choice and its measured cost are in ``docs/rl.md``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from copskin.errors import UsageError, input_file, run_dir
from copskin.io.configs import config_from_dict, config_to_dict, set_dotted
from copskin.io.files import atomic_write_text
from copskin.sim.backend import BACKENDS
from copskin.sim.warp_backend import warp_cuda_available
from copskin.tactile.representations import REPRESENTATIONS

__all__ = ["PPOConfig", "ModelConfig", "CurriculumConfig", "DistillConfig", "RunConfig", "ACTOR_OBS", "ALGORITHMS",
           "preset", "PRESETS", "STEPS_PER_ENV", "INIT_STD", "ARCHS", "HISTORIES", "set_dotted", "check_run_dirs"]

ARCHS = ("gru", "mlp")
#: the paper's stacked-observation lengths for the MLP baseline (any N >= 1 is accepted)
HISTORIES = (3, 5, 10, 20)
#: steps per environment per iteration by task (paper App. E); other tasks default to 16
STEPS_PER_ENV = {"insertion": 64, "balance": 16}
#: the actor's initial action std by task (the paper gives none; rsl-rl's default is 1.0). Balance:
#: with the action scale 0.05 rad, exploration noise of std 1.0 drops the ball in 0.77 s even when
#: its mean is the privileged controller of copskin.tasks.balance_control (7.4 s noise-free; 6.7 s
#: at std 0.2, 2.0 s at 0.5; 32 episodes, docs/rl.md), so returns barely tell a good mean from a bad one
INIT_STD = {"balance": 0.3}
PRESETS = ("cpu", "gpu")
#: what the actor reads: ``actor`` (the representation's observation, as on the robot) or
#: ``teacher`` (true state delayed like the touch: a privileged teacher, :mod:`copskin.tasks.base`)
ACTOR_OBS = ("actor", "teacher")
#: ``ppo`` (rsl-rl PPO) or ``distillation`` (rsl-rl Distillation: the actor imitates a teacher)
ALGORITHMS = ("ppo", "distillation")


@dataclass
class DistillConfig:
    """rsl-rl ``Distillation`` arguments (names as rsl-rl spells them): DAgger-style behaviour
    cloning — the student acts (its Gaussian with the actor's ``init_std`` explores), the
    teacher labels each step, the loss is ``loss_type`` between the student's mean action and
    the teacher's, backpropagated through ``gradient_length`` steps of the recurrent state;
    ``mix_beta``/``mix_updates``/``label_clip``: DAgger's teacher-action mixture and clipped
    labels (:mod:`copskin.rl.distillation`; 0 = rsl-rl's plain ``Distillation``)."""

    num_learning_epochs: int = 2
    gradient_length: int = 8
    learning_rate: float = 1e-3
    max_grad_norm: float = 1.0
    loss_type: str = "mse"
    mix_beta: float = 0.0
    mix_updates: int = 50
    label_clip: float = 0.0

    def rsl_rl(self, seed: int = 0) -> dict:
        """The ``algorithm`` dict: rsl-rl's ``Distillation``, or
        :class:`copskin.rl.distillation.MixedDistillation` when ``mix_beta > 0`` or ``label_clip > 0``."""
        d = dataclasses.asdict(self)
        mix = {k: d.pop(k) for k in ("mix_beta", "mix_updates", "label_clip")}
        if mix["mix_beta"] > 0 or mix["label_clip"] > 0:
            return {"class_name": "copskin.rl.distillation:MixedDistillation", **d, **mix, "mix_seed": int(seed)}
        return {"class_name": "Distillation", **d}

    def validate(self) -> None:
        if not 0.0 <= self.mix_beta <= 1.0 or self.mix_updates < 0 or self.label_clip < 0:
            raise ValueError(f"DistillConfig mix_beta/mix_updates/label_clip: expected β in [0, 1], updates >= 0 and "
                             f"clip >= 0, got {self.mix_beta}, {self.mix_updates}, {self.label_clip}")
        if self.num_learning_epochs < 1 or self.gradient_length < 1:
            raise ValueError(f"DistillConfig num_learning_epochs/gradient_length: expected >= 1, got "
                             f"{self.num_learning_epochs}, {self.gradient_length}")
        if not self.learning_rate > 0:
            raise ValueError(f"DistillConfig learning_rate: expected > 0, got {self.learning_rate}")
        if self.loss_type not in ("mse", "huber"):
            raise ValueError(f"DistillConfig loss_type: expected 'mse' or 'huber', got {self.loss_type!r}")


@dataclass
class CurriculumConfig:
    """A schedule of the task's difficulty (:meth:`copskin.tasks.base.Task.set_difficulty`:
    observation delays, noise and randomization ranges scaled by a level in [0, 1]) over the
    learning iterations: ``start`` up to iteration ``ramp_start``, then linear to ``end`` at
    ``ramp_end``, ``end`` after. The default (1 → 1) is no curriculum: the full task throughout."""

    start: float = 1.0
    end: float = 1.0
    ramp_start: int = 0
    ramp_end: int = 0

    @property
    def enabled(self) -> bool:
        return not (self.start == 1.0 and self.end == 1.0)

    def level(self, iteration: int) -> float:
        """The difficulty at learning iteration ``iteration`` (a step at ``ramp_start`` when
        ``ramp_end == ramp_start``)."""
        if iteration < self.ramp_start or (iteration == self.ramp_start and self.ramp_end > self.ramp_start):
            return float(self.start)
        if iteration >= self.ramp_end:
            return float(self.end)
        f = (iteration - self.ramp_start) / (self.ramp_end - self.ramp_start)
        return float(self.start + f * (self.end - self.start))

    def validate(self) -> None:
        if not (0.0 <= self.start <= 1.0 and 0.0 <= self.end <= 1.0):
            raise ValueError(f"CurriculumConfig start/end: expected levels in [0, 1], got {self.start}, {self.end}")
        if not 0 <= self.ramp_start <= self.ramp_end:
            raise ValueError(f"CurriculumConfig ramp_start/ramp_end: expected 0 <= ramp_start <= ramp_end "
                             f"(iterations), got {self.ramp_start}, {self.ramp_end}")


@dataclass
class PPOConfig:
    """rsl-rl ``PPO`` arguments (names as rsl-rl spells them). ``desired_kl`` with
    ``schedule="adaptive"``: per mini-batch, lr ÷ 1.5 when KL > 2·desired_kl, × 1.5 when
    KL < desired_kl / 2 (bounded to [1e-5, 1e-2] by rsl-rl)."""

    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    clip_param: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95
    value_loss_coef: float = 1.0
    entropy_coef: float = 0.005
    learning_rate: float = 5e-4
    max_grad_norm: float = 1.0
    use_clipped_value_loss: bool = True
    schedule: str = "adaptive"
    desired_kl: float = 0.016

    def validate(self) -> None:
        if self.num_learning_epochs < 1 or self.num_mini_batches < 1:
            raise ValueError(f"PPOConfig num_learning_epochs/num_mini_batches: expected >= 1, got "
                             f"{self.num_learning_epochs}, {self.num_mini_batches}")
        if not (0 < self.gamma <= 1 and 0 <= self.lam <= 1):
            raise ValueError(f"PPOConfig gamma/lam: expected gamma in (0, 1] and lam in [0, 1], got {self.gamma}, {self.lam}")
        if not self.learning_rate > 0 or not self.clip_param > 0:
            raise ValueError(f"PPOConfig learning_rate/clip_param: expected > 0, got {self.learning_rate}, {self.clip_param}")
        if self.schedule not in ("adaptive", "fixed"):
            raise ValueError(f"PPOConfig schedule: expected 'adaptive' or 'fixed', got {self.schedule!r}")


@dataclass
class ModelConfig:
    """One network (actor or critic). ``rnn_hidden_dim = 0`` means no recurrent layer
    (rsl-rl ``MLPModel``); otherwise ``RNNModel`` with one ``rnn_type`` layer stack in front of
    the MLP ``hidden_dims``. ``init_std`` is the actor's initial Gaussian action std (the
    critic has no distribution); ``output_gain`` < 1 scales the actor's initial output layer
    (:class:`copskin.rl.distribution.ScaledGaussian`: initial mean action ≈ 0)."""

    hidden_dims: tuple[int, ...] = (256, 128)
    activation: str = "elu"
    obs_normalization: bool = True
    rnn_type: str = "gru"
    rnn_hidden_dim: int = 256
    rnn_num_layers: int = 1
    init_std: float = 1.0
    output_gain: float = 1.0

    @property
    def recurrent(self) -> bool:
        return self.rnn_hidden_dim > 0

    def validate(self, name: str) -> None:
        if not 0.0 < float(self.output_gain) <= 1.0:
            raise ValueError(f"{name} output_gain: expected 0 < gain <= 1, got {self.output_gain}")
        if not self.hidden_dims or any(int(h) < 1 for h in self.hidden_dims):
            raise ValueError(f"{name} hidden_dims: expected positive layer sizes, got {self.hidden_dims}")
        if self.rnn_hidden_dim < 0 or (self.recurrent and self.rnn_num_layers < 1):
            raise ValueError(f"{name} rnn_hidden_dim/rnn_num_layers: expected >= 0 / >= 1, got "
                             f"{self.rnn_hidden_dim}, {self.rnn_num_layers}")
        if self.recurrent and self.rnn_type not in ("gru", "lstm"):
            raise ValueError(f"{name} rnn_type: expected 'gru' or 'lstm', got {self.rnn_type!r}")

    def rsl_rl(self, actor: bool) -> dict:
        d = {"class_name": "RNNModel" if self.recurrent else "MLPModel",
             "hidden_dims": [int(h) for h in self.hidden_dims], "activation": self.activation,
             "obs_normalization": bool(self.obs_normalization)}
        if self.recurrent:
            d.update(rnn_type=self.rnn_type, rnn_hidden_dim=int(self.rnn_hidden_dim),
                     rnn_num_layers=int(self.rnn_num_layers))
        if actor:
            d["distribution_cfg"] = {"class_name": "GaussianDistribution", "init_std": float(self.init_std),
                                     "std_type": "scalar"}
            if self.output_gain != 1.0:
                d["distribution_cfg"].update(class_name="copskin.rl.distribution:ScaledGaussian",
                                             output_gain=float(self.output_gain))
        return d


def gru_model() -> ModelConfig:
    """The paper's recurrent network: GRU(256) → MLP [256, 128], ELU."""
    return ModelConfig(hidden_dims=(256, 128), rnn_hidden_dim=256)


def mlp_model() -> ModelConfig:
    """The paper's feed-forward baseline: MLP [512, 256, 128], ELU (on stacked observations)."""
    return ModelConfig(hidden_dims=(512, 256, 128), rnn_hidden_dim=0)


@dataclass
class RunConfig:
    """One training run (saved as ``run.yaml``).

    task: a registered task name (``balance``, ``insertion``) or ``"package.module:Class"``;
    obs: contact representation; arch: ``gru`` | ``mlp``; history: stacked observations
    (``mlp``: N >= 1, the paper's 3/5/10/20; ``gru``: 1); seed; num_envs; iterations: learning
    iterations of this run (a resumed run adds its own); device: ``cpu`` | ``cuda`` |
    ``cuda:K``; num_steps_per_env: 0 picks the task's (:data:`STEPS_PER_ENV`);
    save_interval: checkpoint every k iterations (and always the last); task_overrides: extra
    fields of the task's config (``tasks.make`` overrides, e.g. ``ball``, ``episode_s``);
    backend: the physics backend of the training environments, ``batch`` (``mujoco.batch``,
    CPU threads) or ``warp`` (MuJoCo Warp on the learner's GPU; the ``gpu`` preset picks it
    when Warp sees a CUDA device, docs/gpu.md).

    Teacher–student recipe (:mod:`copskin.rl.recipe`): actor_obs: ``actor`` or ``teacher``
    (:data:`ACTOR_OBS`); algorithm: ``ppo`` or ``distillation`` (the actor is the student; the
    teacher's checkpoint is ``teacher`` and its network is read from the ``run.yaml`` beside it);
    init_from: a checkpoint whose actor (or distilled student) starts this run's actor;
    init_from_std: with ``init_from``, the action std the actor starts from instead of the
    checkpoint's (0: keep it; a PPO actor whose std grew past the action clip acts far from its
    deterministic mean, which is what the evaluation runs);
    critic_warmup: iterations at the start with the actor frozen, so a fresh critic learns the
    values of the initial policy before PPO moves it; stage: the recipe stage's name (logged);
    curriculum: the difficulty schedule (:class:`CurriculumConfig`)."""

    task: str = "balance"
    obs: str = "cop"
    arch: str = "gru"
    history: int = 1
    seed: int = 0
    num_envs: int = 128
    iterations: int = 1500
    device: str = "cpu"
    preset: str = "cpu"
    backend: str = "batch"
    num_steps_per_env: int = 0
    save_interval: int = 50
    nthread: int = 1
    torch_threads: int = 1
    logger: str = "tensorboard"
    actor_obs: str = "actor"
    algorithm: str = "ppo"
    teacher: str = ""
    init_from: str = ""
    init_from_std: float = 0.0
    critic_warmup: int = 0
    stage: str = ""
    teacher_obs: str = "teacher"
    teacher_model: ModelConfig = field(default_factory=lambda: ModelConfig(hidden_dims=(256, 128), rnn_hidden_dim=0))
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    distill: DistillConfig = field(default_factory=DistillConfig)
    task_overrides: dict = field(default_factory=dict)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    actor: ModelConfig = field(default_factory=gru_model)
    critic: ModelConfig = field(default_factory=gru_model)

    def __post_init__(self):
        if self.num_steps_per_env == 0:
            self.num_steps_per_env = STEPS_PER_ENV.get(self.task, 16)

    def validate(self) -> None:
        if self.obs not in REPRESENTATIONS:
            raise ValueError(f"RunConfig obs: expected one of {REPRESENTATIONS}, got {self.obs!r}")
        if self.arch not in ARCHS:
            raise ValueError(f"RunConfig arch: expected one of {ARCHS}, got {self.arch!r}")
        if int(self.history) < 1:
            raise ValueError(f"RunConfig history: expected N >= 1 stacked observations, got {self.history}")
        if self.arch == "gru" and self.history != 1:
            raise ValueError(f"RunConfig history: the gru architecture keeps its own memory (history 1), got {self.history}")
        for k in ("num_envs", "iterations", "num_steps_per_env", "save_interval", "nthread", "torch_threads"):
            if int(getattr(self, k)) < 1:
                raise ValueError(f"RunConfig {k}: expected >= 1, got {getattr(self, k)}")
        if not (self.device == "cpu" or self.device.startswith("cuda")):
            raise ValueError(f"RunConfig device: expected 'cpu', 'cuda' or 'cuda:K', got {self.device!r}")
        if self.preset not in PRESETS:
            raise ValueError(f"RunConfig preset: expected one of {PRESETS}, got {self.preset!r}")

        if self.backend not in BACKENDS:
            raise ValueError(f"RunConfig backend: expected one of {BACKENDS}, got {self.backend!r}")
        if self.logger != "tensorboard":
            raise ValueError(f"RunConfig logger: expected 'tensorboard' (rsl-rl writes checkpoints through its "
                             f"writer), got {self.logger!r}")
        if self.actor_obs not in ACTOR_OBS:
            raise ValueError(f"RunConfig actor_obs: expected one of {ACTOR_OBS}, got {self.actor_obs!r}")
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"RunConfig algorithm: expected one of {ALGORITHMS}, got {self.algorithm!r}")
        if self.algorithm == "distillation" and not self.teacher:
            raise ValueError("RunConfig teacher: distillation needs the teacher's checkpoint (model_<k>.pt of a "
                             "run with actor_obs=teacher)")
        if not self.init_from_std >= 0:
            raise ValueError(f"RunConfig init_from_std: expected an action std >= 0 (0: the checkpoint's), got "
                             f"{self.init_from_std}")
        if self.critic_warmup < 0:
            raise ValueError(f"RunConfig critic_warmup: expected >= 0 iterations, got {self.critic_warmup}")
        self.curriculum.validate()
        self.distill.validate()
        self.ppo.validate()
        self.actor.validate("RunConfig actor")
        self.critic.validate("RunConfig critic")

    @property
    def name(self) -> str:
        """A run's directory name: ``<obs>-<arch>[<N>]-s<seed>``."""
        arch = self.arch + (str(self.history) if self.arch == "mlp" else "")
        who = "teacher" if self.actor_obs == "teacher" else self.obs
        return f"{who}-{arch}-s{self.seed}"

    def rsl_rl_dict(self) -> dict:
        """The rsl-rl 5.x ``OnPolicyRunner`` config (``Distillation`` for ``algorithm="distillation"``)."""
        self.validate()
        if self.algorithm == "distillation":
            return {
                "num_steps_per_env": int(self.num_steps_per_env),
                "save_interval": int(self.save_interval),
                "obs_groups": {"student": ["actor"], "teacher": [self.teacher_obs]},
                "algorithm": self.distill.rsl_rl(self.seed),
                "student": self.actor.rsl_rl(actor=True),
                "teacher": self.teacher_model.rsl_rl(actor=True),
                "logger": "tensorboard",
                "check_for_nan": True,
                "run_name": self.name,
            }
        return {
            "num_steps_per_env": int(self.num_steps_per_env),
            "save_interval": int(self.save_interval),
            "obs_groups": {"actor": [self.actor_obs], "critic": ["critic"]},
            "algorithm": {"class_name": "PPO", **dataclasses.asdict(self.ppo)},
            "actor": self.actor.rsl_rl(actor=True),
            "critic": self.critic.rsl_rl(actor=False),
            "logger": "tensorboard",
            "check_for_nan": True,
            "run_name": self.name,
        }

    def save(self, path) -> Path:
        import yaml

        atomic_write_text(path, yaml.safe_dump(config_to_dict(self), sort_keys=False))
        return Path(path)

    @classmethod
    def load(cls, path) -> "RunConfig":
        import yaml

        d = yaml.safe_load(Path(path).read_text())
        return config_from_dict(cls, d)


def preset(name: str, task: str = "balance", obs: str = "cop", arch: str = "gru", history: int | None = None,
           seed: int = 0, **overrides) -> RunConfig:
    """A :class:`RunConfig` from preset ``name`` (``cpu`` | ``gpu``) for ``task``/``obs``/``arch``;
    ``overrides`` set any other field (``num_envs``, ``iterations``, ``device``, ``backend`` ...).
    The ``gpu`` preset's backend is ``warp`` when MuJoCo Warp is installed and sees a CUDA
    device, else ``batch``."""
    if name not in PRESETS:
        raise ValueError(f"preset name: expected one of {PRESETS}, got {name!r}")
    if arch not in ARCHS:
        raise ValueError(f"preset arch: expected one of {ARCHS}, got {arch!r}")
    if history is None:
        history = 5 if arch == "mlp" else 1
    model = gru_model if arch == "gru" else mlp_model
    base = dict(num_envs=128, iterations=1500, device="cpu", save_interval=50) if name == "cpu" else \
        dict(num_envs=4096, iterations=3000, device="cuda", save_interval=100, nthread=16)
    if name == "gpu" and "backend" not in overrides:
        base["backend"] = "warp" if warp_cuda_available() else "batch"
    base.update(overrides)
    actor = model()
    actor.init_std = INIT_STD.get(task, actor.init_std)
    cfg = RunConfig(task=task, obs=obs, arch=arch, history=int(history), seed=int(seed), preset=name,
                    actor=actor, critic=model(), **base)
    cfg.validate()
    return cfg


def check_run_dirs(runs, flag: str = "RUN", checkpoint=None, need_checkpoint: bool = True,
                   need: tuple[str, ...] = ()) -> list[Path]:
    """The run directories ``runs`` of a command line, checked before any work: each exists and
    holds a readable ``run.yaml`` (and, ``need_checkpoint`` without ``checkpoint``, a
    ``model_<k>.pt``; and every file of ``need``); with ``checkpoint`` there must be exactly one
    run and the file must exist. Raises :class:`~copskin.errors.UsageError` naming the path as
    the user typed it."""
    import yaml

    if checkpoint is not None:
        if len(runs) != 1:
            raise UsageError(f"--checkpoint: expected exactly one {flag}, got {len(runs)}")
        input_file(checkpoint, "--checkpoint")
    files = ("run.yaml",) + (("model_*.pt",) if need_checkpoint and checkpoint is None else ()) + tuple(need)
    out = []
    for r in runs:
        d = run_dir(r, flag, need=files)
        try:
            RunConfig.load(d / "run.yaml")
        except (ValueError, TypeError, yaml.YAMLError) as exc:
            raise UsageError(f"{flag} {r}: its run.yaml is not a copskin run config ({exc})") from exc
        out.append(d)
    return out
