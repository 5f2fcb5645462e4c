"""Options of :func:`copskin.calibration.orientation.fit_orientations` (:class:`FitConfig`),
in their own module so that the fit's stages (:mod:`.joint_stage`) can take them without
importing the fit."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from copskin.tactile.cop import DEFAULT_LAM, DEFAULT_SIGMA_PER_PITCH

from .joint import JointConfig

__all__ = ["FitConfig", "INITS"]

INITS = ("nominal", "lstsq")


@dataclass
class FitConfig:
    """Options of :func:`fit_orientations` (saved with the result).

    ``sigma_per_pitch``/``lam``: the mapping's spread and regularisation at the start;
    ``learn_mapping``: fit ``σ`` and ``λ`` jointly; ``learn_gain``: fit a global force gain
    (started at its least-squares value); ``rounds``: re-estimate the CoP points with the
    refined estimator at the current rotations between rounds of ``steps`` Adam steps;
    ``mapping``: ``"cop"`` (the paper's CoP force) or ``"sum"`` (``f = g Σ_i R_i f_T,i``, a
    force-conserving alternative); ``loss``: ``"mse"`` or ``"scale_free"`` (see ``_loss``).
    ``joint``: Levenberg–Marquardt iterations of the errors-in-variables refinement
    (:mod:`.joint`) after the Adam rounds (0: the Adam fit alone); ``gains``: its readings'
    gains (``"none"``, ``"global"``, ``"taxel"``); ``tau_noise``/``taxel_noise``: its noise
    levels (N·m, N; ``None``: measured from the idle frames); ``joint_chi2_max``: the joint
    result is used only when its reduced χ² is at most this (the mapping explains readings and
    torques to their noise); otherwise the Adam rotations are kept and a warning says why.
    ``joint_model``: the readings' model of the refinement (:data:`copskin.calibration.joint.MODELS`):
    ``"cop"``, ``"parallel"``, or ``"auto"`` — the CoP mapping first, the parallel model when
    the mapping's χ² exceeds ``joint_chi2_max``; ``"symmetric"`` — the symmetry-constrained
    learned response of :mod:`.symmetric` (not in ``auto``: a candidate of its own in the held-out
    selection). ``tare_correction``: the refinement also
    estimates the common error of each tare (:mod:`.joint`, "Tare correction").
    """

    steps: int = 100
    lr: float = 0.1
    init: str = "nominal"
    ridge: float = 1e-3
    mapping: str = "cop"
    loss: str = "mse"
    sigma_per_pitch: float = DEFAULT_SIGMA_PER_PITCH
    lam: float = DEFAULT_LAM
    learn_mapping: bool = False
    learn_gain: bool = True
    rounds: int = 1
    flag_deg: float = 2.0
    min_samples: int = 20
    seed: int = 0
    joint: int = 30
    gains: str = "global"
    joint_chi2_max: float = 1.5
    joint_model: str = "auto"
    tau_noise: float | None = None
    taxel_noise: float | None = None
    tare_correction: bool = True

    def validate(self) -> None:
        if int(self.steps) < 0:
            raise ValueError(f"FitConfig steps: expected >= 0, got {self.steps}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"FitConfig lr: expected a positive learning rate, got {self.lr}")
        if int(self.rounds) < 1:
            raise ValueError(f"FitConfig rounds: expected >= 1, got {self.rounds}")
        if self.mapping not in ("cop", "sum"):
            raise ValueError(f"FitConfig mapping: expected 'cop' (the paper's CoP force) or 'sum', got {self.mapping!r}")
        if self.loss not in ("mse", "scale_free"):
            raise ValueError(f"FitConfig loss: expected 'mse' or 'scale_free', got {self.loss!r}")
        if self.init not in INITS:
            raise ValueError(f"FitConfig init: expected one of {INITS}, got {self.init!r}")
        if self.joint_model not in ("auto", "cop", "parallel", "symmetric"):
            raise ValueError(f"FitConfig joint_model: expected 'auto', 'cop', 'parallel' or 'symmetric', "
                             f"got {self.joint_model!r}")
        if not self.joint_chi2_max > 0:
            raise ValueError(f"FitConfig joint_chi2_max: expected > 0, got {self.joint_chi2_max}")
        if int(self.joint) < 0:
            raise ValueError(f"FitConfig joint: expected >= 0 Levenberg–Marquardt iterations, got {self.joint}")
        JointConfig(gains=self.gains, tau_noise=self.tau_noise, taxel_noise=self.taxel_noise).validate()
        if not (self.sigma_per_pitch > 0 and self.lam >= 0 and self.ridge >= 0):
            raise ValueError("FitConfig: expected sigma_per_pitch > 0, lam >= 0, ridge >= 0")

    def to_dict(self) -> dict:
        return asdict(self)
