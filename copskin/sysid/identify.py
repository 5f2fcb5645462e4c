"""Actuator identification: per-joint stiffness, damping, friction (and optionally armature)
that make the simulated hand reproduce a recording of played-back probes.

Objective (the paper's): the mean squared error between simulated and recorded joint angles,

    J(x) = (1/M) Σ_j Σ_{t ∈ T_j} (q_sim,j(t; x) − q_rec,j(t))²     (rad²)

over the fitted joints ``j`` and their recorded samples ``T_j``, ``M`` the number of terms.
``samples="all"`` (default) takes every sample of the recording for every fitted joint: with
white measurement noise that is the maximum-likelihood estimate, and a joint holding while
its neighbours move still tells its stiffness and damping from the reaction it feels
(:func:`parameter_std` measures what that is worth, docs/sysid.md §4). ``samples="probed"``
keeps only the samples of the segments that probe joint ``j`` (hold and body; every sample for
a recording without segments). ``q_sim`` replays the recorded targets
(:class:`~copskin.sysid.replay.Replay`);
``x`` is the log-parameter vector of :class:`~copskin.sysid.space.ParameterSpace`. The
parameters not fitted keep the nominal values: the hand's own gains ``kp``, ``kv`` and the
defaults of :class:`~copskin.robot.dynamics.HandDynamics`.

``mode="all"`` fits every joint's parameters at once; ``mode="joint"`` fits one joint at a
time (its own samples, the others held at their current estimates), ``sweeps`` times over
the joints, splitting the budget evenly. Methods: :mod:`copskin.sysid.methods`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from copskin.robot.dynamics import HandDynamics
from copskin.robot.hand_data import JOINT_NAMES

from .methods import METHODS
from .probes import DictConfig, resolve_joints
from .recording import SysidRecording
from .replay import Replay
from .space import ParameterSpace, default_bounds

__all__ = ["FitConfig", "FitResult", "Objective", "fit", "fit_with_delay", "nominal_dynamics", "DEFAULT_BUDGET",
           "noise_floor", "NOISE_WARN_RATIO", "parameter_std"]

#: a fit whose RMS residual exceeds this many times the measurement noise does not explain the motion
NOISE_WARN_RATIO = 1.5


def noise_floor(q: np.ndarray) -> float:
    """Measurement noise of joint angles ``q (T, J)`` (rad, std), from their third differences:
    for white noise ``Δ³q`` has variance ``20 σ²``, while smooth motion contributes
    ``q⃛ Δt³`` (≈ 0.03 mrad for a 3 Hz, 0.2 rad chirp at 200 Hz); the median absolute value
    (``0.6745 · √20 σ`` for Gaussian noise) makes steps and other jumps irrelevant:
    ``σ̂ = median |Δ³q| / (0.6745 √20)`` over every joint and sample. A perfect fit leaves an
    RMS residual of ``σ̂``; the noise-free recording gives 0."""
    d3 = np.diff(np.asarray(q, dtype=np.float64), n=3, axis=0)
    d3 = d3[np.isfinite(d3)]
    if d3.size == 0:
        raise ValueError("q: expected at least 4 finite samples to estimate the measurement noise")
    return float(np.median(np.abs(d3)) / (0.6744897501960817 * math.sqrt(20.0)))

#: rollouts per method when ``budget`` is not given (stack.md's comparison budgets)
DEFAULT_BUDGET = {"lsq": 400, "cmaes": 1000, "bo": 300}


def nominal_dynamics(kp: float, kv: float) -> HandDynamics:
    """The model a task uses without identification: its gains, the other defaults."""
    return HandDynamics(kp=float(kp), kv=float(kv))


@dataclass
class FitConfig(DictConfig):
    """Settings of :func:`fit` (saved in the actuator file)."""

    method: str = "lsq"
    parameters: Sequence[str] = ("kp", "kv", "frictionloss")
    joints: Sequence[str] | str | None = None
    mode: str = "all"
    sweeps: int = 1
    budget: int | None = None
    seed: int = 0
    threads: int | None = None
    replay: str = "continuous"
    samples: str = "all"
    command_delay: float = 0.0
    bounds: dict | None = None
    hand_config: dict | None = None

    def validate(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method: expected one of {sorted(METHODS)}, got {self.method!r}")
        if self.mode not in ("all", "joint"):
            raise ValueError(f"mode: expected 'all' or 'joint', got {self.mode!r}")
        if self.samples not in ("all", "probed"):
            raise ValueError(f"samples: expected 'all' or 'probed', got {self.samples!r}")
        if self.budget is not None and int(self.budget) < 1:
            raise ValueError(f"budget: expected a positive number of rollouts, got {self.budget}")
        if int(self.sweeps) < 1:
            raise ValueError(f"sweeps: expected >= 1, got {self.sweeps}")



class Objective:
    """``J`` and its residuals for the joints of ``space``, around ``base`` parameters.

    Keeps every evaluation's running best (``best_x``, ``best_cost``) and a ``history`` of
    ``(rollouts, seconds, best cost)`` after each call; ``callback(rollouts, best)`` is told too.
    """

    def __init__(self, replay: Replay, space: ParameterSpace, base: HandDynamics,
                 callback: Callable[[int, float], None] | None = None, samples: str = "all"):
        self.replay, self.space, self.base, self.callback = replay, space, base, callback
        if samples not in ("all", "probed"):
            raise ValueError(f"samples: expected 'all' or 'probed', got {samples!r}")
        rec = replay.rec
        self._cols, self._rows = [], []
        for j in space.joints:
            mask = np.zeros(len(rec.time), dtype=bool)
            for s in rec.segments:
                if not s.joints or j in s.joints:
                    mask |= (rec.time >= s.start - 1e-9) & (rec.time < s.end - 1e-9)
            mask &= replay.covered
            if not mask.any():
                raise ValueError(f"joints: {j} is not probed in the recording (no segment moves it)")
            if samples == "all":
                mask = replay.covered.copy()
            self._rows.append(np.nonzero(mask)[0])
            self._cols.append(JOINT_NAMES.index(j))
        self._meas = np.concatenate([rec.q[r, c] for r, c in zip(self._rows, self._cols)])
        self.m = len(self._meas)
        self.best_x, self.best_cost = None, math.inf
        self.history: list[tuple[int, float, float]] = []
        self.t0 = time.perf_counter()
        self.rollouts0 = replay.rollouts

    def residuals(self, X: np.ndarray) -> np.ndarray:
        """``(n, M)`` residuals ``(q_sim − q_rec)/√M`` for the ``n`` log-parameter rows of ``X``."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        sim = self.replay.simulate([self.space.to_dynamics(x, self.base) for x in X])
        r = np.concatenate([sim[:, rows, c] for rows, c in zip(self._rows, self._cols)], axis=1)
        r = (r - self._meas[None]) / math.sqrt(self.m)
        r = np.where(np.isfinite(r), r, 1.0)  # a diverged simulation counts as a large error
        cost = (r ** 2).sum(axis=1)
        i = int(np.argmin(cost))
        if cost[i] < self.best_cost:
            self.best_cost, self.best_x = float(cost[i]), X[i].copy()
        n = self.replay.rollouts - self.rollouts0
        self.history.append((n, time.perf_counter() - self.t0, self.best_cost))
        if self.callback is not None:
            self.callback(n, self.best_cost)
        return r

    def cost(self, X: np.ndarray) -> np.ndarray:
        """``(n,)`` objective values ``J`` (rad²)."""
        return (self.residuals(X) ** 2).sum(axis=1)


@dataclass
class FitResult:
    """What :func:`fit` found. Costs are ``J`` in rad²; ``history`` rows are
    ``(rollouts, seconds, best J so far, its log-parameters x)`` over the whole fit."""

    dynamics: HandDynamics
    nominal: HandDynamics
    space: ParameterSpace
    cost_before: float
    cost_after: float
    rollouts: int
    seconds: float
    history: list = field(default_factory=list)
    config: FitConfig = field(default_factory=FitConfig)
    noise: float | None = None
    delay_scan: list | None = None
    reverted: bool = False

    def rejections(self, accept_ratio: float = NOISE_WARN_RATIO) -> list[str]:
        """Reasons not to use the parameters at all (``copskin sysid fit`` then keeps the
        nominal model and exits 3): the RMS residual is above ``accept_ratio`` × the
        recording's measurement noise, so the model does not explain the motion and the
        parameters absorb model error — they can end further from the truth than the nominal
        start (a 10 ms delay unmodelled gave parameters up to 88 % wrong, docs/sysid.md; on the
        emulated world's hand, its 20 ms latency unmodelled left 2.9x the noise and kp up to
        69 % wrong, median 26 % against the nominal model's 17.6 %, docs/world.md). A fit that
        did not improve on the nominal model (:attr:`reverted`) is rejected only if the nominal
        model fails that test too (if it passes, the nominal parameters are the answer)."""
        if not self.noise or self.rms_after_mrad <= accept_ratio * self.noise_mrad:
            return []
        out = [f"the RMS residual ({self.rms_after_mrad:.3f} mrad) is {self.rms_after_mrad / self.noise_mrad:.1f}x "
               f"the recording's measurement noise ({self.noise_mrad:.3f} mrad), above the accepted "
               f"{accept_ratio:g}x: the model does not explain the motion (an unmodelled command delay? try "
               f"--fit-delay), so the parameters would absorb model error"]
        if self.reverted:
            out.append(f"the fit did not lower the trajectory error below the nominal model's "
                       f"({self.rms_before_mrad:.3f} mrad)")
        return out

    @property
    def noise_mrad(self) -> float | None:
        """The recording's measurement noise (:func:`noise_floor`), mrad."""
        return None if self.noise is None else 1e3 * self.noise

    def warnings(self) -> list[str]:
        """Reasons not to trust the parameters: a residual above :data:`NOISE_WARN_RATIO` × the
        measurement noise means the model does not explain the motion (an unmodelled command
        delay, backlash, a wrong gain), and the parameters absorb the difference (issue 16: a
        10 ms delay not in the model left 3.5× the noise and parameters up to 88 % wrong)."""
        out = [f"the fit did not improve on the nominal model: the result is the nominal model "
               f"(RMS {self.rms_before_mrad:.3f} mrad)"] if self.reverted else []
        if not self.noise:
            return out
        ratio = self.rms_after_mrad / self.noise_mrad
        if ratio <= NOISE_WARN_RATIO:
            return out
        return out + [f"the RMS residual after the fit ({self.rms_after_mrad:.3f} mrad) is {ratio:.1f}x the recording's "
                f"measurement noise ({self.noise_mrad:.3f} mrad, from the third differences of q): the model does "
                f"not explain the motion (an unmodelled command delay? try --command-delay), so the parameters "
                f"absorb model error"]

    @property
    def rms_before_mrad(self) -> float:
        return 1e3 * math.sqrt(self.cost_before)

    @property
    def rms_after_mrad(self) -> float:
        return 1e3 * math.sqrt(self.cost_after)

    def values(self) -> np.ndarray:
        """``(joints, parameters)`` identified physical values."""
        return self.space.values(self.dynamics)


def fit(rec: SysidRecording, config: FitConfig | None = None, *, progress: Callable[[int, float], None] | None = None,
        **overrides) -> FitResult:
    """Identify the parameters of ``config`` from ``rec`` (see the module docstring).

    ``overrides`` replace fields of ``config``. ``progress(rollouts, best J)`` is called after
    every simulation batch. Returns a :class:`FitResult` whose ``dynamics`` is the nominal
    model with the identified values in place.
    """
    cfg = FitConfig(**{**(config or FitConfig()).to_dict(), **overrides})
    cfg.validate()
    if rec.q is None:
        raise ValueError("rec: expected a recording with measured q, got a plan")
    joints = resolve_joints(cfg.joints) if cfg.joints is not None else rec.probed_joints()
    if not joints:
        raise ValueError("joints: the recording has no probe segments; name the joints to fit")
    nominal = nominal_dynamics(rec.kp, rec.kv)
    bounds = {**default_bounds(rec.kp, rec.kv), **(cfg.bounds or {})}
    space = ParameterSpace(joints, tuple(cfg.parameters), bounds, nominal)
    budget = int(cfg.budget or DEFAULT_BUDGET[cfg.method])
    method = METHODS[cfg.method]
    t0 = time.perf_counter()
    history: list = []
    with Replay(rec, cfg.hand_config, mode=cfg.replay, threads=cfg.threads, command_delay=cfg.command_delay) as rp:
        full = Objective(rp, space, nominal, samples=cfg.samples)
        before = float(full.cost(space.x0()[None])[0])
        current = nominal
        blocks = [space] if cfg.mode == "all" else [space.subspace([j]) for j in joints] * int(cfg.sweeps)
        per_block = max(1, (budget - 1) // len(blocks))
        for sub in blocks:
            obj = Objective(rp, sub, current, samples=cfg.samples)
            if cfg.mode == "all":
                def tell(n, best, obj=obj):
                    history.append((rp.rollouts, time.perf_counter() - t0, best, obj.best_x.copy()))
                    if progress is not None:
                        progress(rp.rollouts, best)

                obj.callback = tell
            method(obj, sub.from_dynamics(current).clip(sub.lower, sub.upper), per_block, seed=cfg.seed)
            if obj.best_x is not None:
                current = sub.to_dynamics(obj.best_x, current)
            if cfg.mode == "joint":
                c = float(full.cost(space.from_dynamics(current)[None])[0])
                history.append((rp.rollouts, time.perf_counter() - t0, c, space.from_dynamics(current)))
                if progress is not None:
                    progress(rp.rollouts, c)
        after = float(full.cost(space.from_dynamics(current)[None])[0])
        reverted = not after < before  # no improvement at all (the result is the nominal model)
        if after > before:  # never hand back something worse than the start
            current, after = nominal, before
        rollouts = rp.rollouts
    cols = [JOINT_NAMES.index(j) for j in joints]
    return FitResult(current, nominal, space, before, after, rollouts, time.perf_counter() - t0, history, cfg,
                     noise=noise_floor(rec.q[:, cols]), reverted=bool(reverted))


def fit_with_delay(rec: SysidRecording, config: FitConfig | None = None, *, delays: Sequence[float],
                   progress: Callable[[int, float], None] | None = None, **overrides) -> FitResult:
    """The command delay as a parameter: :func:`fit` at each of ``delays`` (s; a grid, e.g. the
    simulation timestep's multiples up to the largest plausible delay), each with the config's
    budget, and the fit with the lowest objective ``J`` returned (its ``config.command_delay``
    is the identified delay; ``history`` is that fit's). ``delay_scan`` on the result lists
    ``(delay, J)`` for every grid point. The delay enters the replay as a shift of the targets
    (``zoh_controls``), so it is scanned rather than differentiated."""
    grid = [float(d) for d in delays]
    if not grid or any(not (d >= 0 and math.isfinite(d)) for d in grid):
        raise ValueError(f"delays: expected non-negative finite seconds, got {list(delays)}")
    best, scan = None, []
    for d in grid:
        res = fit(rec, config, progress=progress, **{**overrides, "command_delay": d})
        scan.append((d, res.cost_after))
        if best is None or res.cost_after < best.cost_after:
            best = res
    best.delay_scan = scan
    return best


def parameter_std(rec: SysidRecording, dynamics: HandDynamics, *, joints: Sequence[str] | None = None,
                  parameters: Sequence[str] = ("kp", "kv", "frictionloss"), noise: float | None = None,
                  samples: str = "all", command_delay: float = 0.0, replay: str = "continuous",
                  hand_config: dict | None = None, threads: int | None = None, step: float = 1e-3,
                  covariance: bool = False) -> np.ndarray:
    """Cramér-Rao bound of the fit's parameters: the ``(joints, parameters)`` standard deviations
    of ``log`` of each parameter (≈ relative errors; ×100 for %) that any unbiased estimate from
    ``rec`` has at least, with white measurement noise of std ``noise`` rad (default: the
    recording's :func:`noise_floor`) and the model at ``dynamics``:

        Cov(x̂) ≥ σ² (Jᵀ J)⁻¹,    J = ∂q_sim / ∂x   (every objective sample, x = log parameters)

    ``J`` by forward differences (step ``step`` in log space, ``n + 1`` rollouts in one call).
    At the true parameters this says what a probe plan can identify before any noise is drawn
    (``benchmarks/sysid_methods.py --crb``); at the fitted ones it is the fit's error bar.
    ``covariance=True`` returns the ``(n, n)`` bound on the covariance of ``x`` instead
    (joint-major, as :class:`~copskin.sysid.space.ParameterSpace`). Where a parameter's effect is
    not smooth (torque saturation, stick-slip) forward differences can overstate ``J``, and the
    bound then reads too small for that parameter."""
    nominal = nominal_dynamics(rec.kp, rec.kv)
    joints = resolve_joints(joints) if joints is not None else rec.probed_joints()
    space = ParameterSpace(tuple(joints), tuple(parameters), default_bounds(rec.kp, rec.kv), nominal)
    x = space.from_dynamics(dynamics)
    if not np.all(np.isfinite(x)):
        raise ValueError("dynamics: expected positive values of the fitted parameters")
    with Replay(rec, hand_config, mode=replay, threads=threads, command_delay=command_delay) as rp:
        obj = Objective(rp, space, dynamics, samples=samples)
        X = np.vstack([x[None], x[None] + step * np.eye(space.size)])
        R = obj.residuals(X) * math.sqrt(obj.m)
    J = ((R[1:] - R[0][None]) / step).T
    sigma = noise_floor(rec.q[:, [JOINT_NAMES.index(j) for j in joints]]) if noise is None else float(noise)
    cov = sigma ** 2 * np.linalg.pinv(J.T @ J)
    if covariance:
        return cov
    return np.sqrt(np.clip(np.diag(cov), 0.0, None)).reshape(len(joints), len(parameters))
