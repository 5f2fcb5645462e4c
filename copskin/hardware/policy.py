"""An exported policy and its observation, on hardware: the pieces ``copskin deploy`` runs.

* :func:`load_sidecar` — the export's ``policy.yaml`` (observation layout, control rate,
  action pipeline parameters);
* :class:`Policy` — ``.onnx`` through ONNX Runtime or ``.pt`` TorchScript, recurrent state
  carried across calls;
* :class:`ObservationBuilder` — ``[q (16) | a_{t−1} (16) | contact encoding]`` from hardware
  signals with the training code's own pieces, checked name by name against the sidecar. For
  the CoP-based representations the taxel forces first pass the hardware
  :class:`~copskin.hardware.contact_gate.ContactGate` (connected active set + hysteresis: no
  phantom contact from idle noise) unless ``contact_gate=False``; ``taxel`` and ``base`` are
  not gated.
"""

from __future__ import annotations

import collections
import logging
from pathlib import Path

import numpy as np
import torch

from copskin.robot.hand_data import JOINT_NAMES, MODULE_PLACEMENTS
from copskin.robot.pads import surface_normal_force
from copskin.tactile.cop import CoPResult
from copskin.tactile.multi import MultiCoPModel
from copskin.tactile.representations import encode, layout, mask_taxels
from copskin.tactile.xela import allegro_right

from .contact_gate import ContactGate

__all__ = ["Policy", "ObservationBuilder", "load_sidecar", "deploy_estimator", "COP_NORMALS"]

#: the normal the normal-only CoP observation projects on (:class:`ObservationBuilder`)
COP_NORMALS = ("estimate", "surface")

log = logging.getLogger(__name__)


def load_sidecar(policy_path: str | Path, sidecar: str | Path | None = None) -> dict:
    """The export's ``policy.yaml`` (next to the policy unless given)."""
    path = Path(sidecar) if sidecar is not None else Path(policy_path).with_name("policy.yaml")
    if not path.exists():
        raise ValueError(f"sidecar: {path} not found; deploy needs the policy.yaml written by `copskin export`")
    try:
        return _read_sidecar(path)
    except ValueError as e:
        raise ValueError(f"sidecar {path}: {e}") from None


def _read_sidecar(path: Path) -> dict:
    import yaml

    try:
        side = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"not valid YAML ({e})") from None
    if not isinstance(side, dict):
        raise ValueError("expected a YAML mapping, the policy.yaml written by `copskin export`")
    for key in ("observation", "control", "action", "representation"):
        if key not in side:
            raise ValueError(f"missing '{key}'")
    return side


class Policy:
    """An exported policy: ``.onnx`` through ONNX Runtime or ``.pt`` TorchScript.

    ``act(obs (D,)) → actions (A,)``; the GRU hidden state is kept between calls and zeroed
    by :meth:`reset`."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.exists():
            raise ValueError(f"policy: {self.path} not found")
        if self.path.suffix == ".onnx":
            import onnxruntime as ort

            self.session = ort.InferenceSession(str(self.path), providers=["CPUExecutionProvider"])
            inputs = {i.name: i for i in self.session.get_inputs()}
            self.obs_name = next(n for n in inputs if n.startswith("obs"))
            self.h_name = next((n for n in inputs if n.startswith("h")), None)
            self.h_shape = None if self.h_name is None else [int(d) for d in inputs[self.h_name].shape]
            self.kind = "onnx"
        elif self.path.suffix == ".pt":
            self.module = torch.jit.load(str(self.path))
            self.kind = "jit"
        else:
            raise ValueError(f"policy: expected a .onnx or .pt file, got {self.path.name}")
        self.reset()

    def reset(self) -> None:
        if self.kind == "onnx":
            self.h = None if self.h_name is None else np.zeros(self.h_shape, np.float32)
        elif hasattr(self.module, "reset"):
            self.module.reset()

    def act(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, np.float32)[None]
        if self.kind == "onnx":
            feed = {self.obs_name: x}
            if self.h is not None:
                feed[self.h_name] = self.h
            out = self.session.run(None, feed)
            if self.h is not None:
                self.h = out[1]
            return np.asarray(out[0][0], np.float64)
        with torch.inference_mode():
            return self.module(torch.from_numpy(x))[0].double().numpy()


def deploy_estimator(sidecar: dict, cop_method: str | None = None, cop_normal: str | None = None) -> tuple[str, str]:
    """The taxels → CoP estimator and projection normal of the deploy observation: the given
    ones; else, for a policy whose training observation went through the taxels (sidecar
    ``observation.round_trip`` or ``taxel_mask > 0``), the ones it trained on; else
    ``("refined", "surface")``, which reproduce the simulator's contact CoP (ObservationBuilder)."""
    obs = sidecar.get("observation", {})
    through = bool(obs.get("round_trip")) or float(obs.get("taxel_mask") or 0.0) > 0
    trained = (obs.get("cop_method", "paper"), obs.get("cop_normal", "estimate")) if through else ("refined", "surface")
    return (cop_method or trained[0]), (cop_normal or trained[1])


class ObservationBuilder:
    """The actor observation of the sidecar's task and representation, from hardware signals;
    ``contact_gate`` (default True) gates the taxel forces of CoP-based representations, with
    thresholds scaled to ``gate_noise`` (per-axis noise, N) when given; ``cop_method`` the
    taxels → CoP estimator (:class:`~copskin.tactile.multi.MultiCoPModel`: ``"refined"``, the
    default, or ``"paper"``, the paper's weighted mean); ``cop_normal`` the normal that the
    normal-only observation projects the force on: ``"surface"`` (the default, the simulator's:
    the inward normal of the module's sensing surface at the estimated point,
    :func:`copskin.robot.pads.pad_normals`, so hardware and training project alike) or
    ``"estimate"`` (the estimator's ``n_cop``, the paper's).

    Defaults (``None``, :func:`deploy_estimator`): a policy that observed its touch through the
    taxels in training (``round_trip`` or a taxel mask) gets the estimator it trained on; every
    other policy gets ``"refined"`` + ``"surface"``. Why: such policies train on the simulator's
    contact CoP (the true point, the force projected on the surface normal there). The paper's estimator of the same contact, through
    the taxels, is far from it where contacts lie at the edge of the taxel area — at the balance
    plate's contacts 0.59 of the force, 3.1 mm off and 26° turned (median;
    ``experiments/roundtrip_contacts.py``), and the shipped cop policy falls at 0.7 s through it
    in simulation and in the emulator (16 s with refined + surface; docs/results.md).

    ``taxel_mask`` (fraction in [0, 1], default 0): zero that fraction of each module's taxel
    readings, a fresh random subset every tick (``torch`` generator seeded ``mask_seed``), before
    the gate and the estimator — the paper's masked-taxel test (Table 1, 40 %) on a real skin, as
    the simulator's ``taxel_mask`` does to its ``cop_to_taxels`` readings."""

    def __init__(self, sidecar: dict, contact_gate: bool = True, gate_noise: float | None = None,
                 cop_method: str | None = None, cop_normal: str | None = None, taxel_mask: float = 0.0,
                 mask_seed: int = 0):
        if not (isinstance(taxel_mask, (int, float)) and 0.0 <= float(taxel_mask) <= 1.0):
            raise ValueError(f"taxel_mask: expected a fraction in [0, 1], got {taxel_mask!r}")
        self.taxel_mask = float(taxel_mask)
        self._mask_gen = torch.Generator().manual_seed(int(mask_seed))
        obs = sidecar["observation"]
        self.rep = sidecar["representation"]
        self.modules = tuple(obs["modules"])
        self.normal_only = bool(obs.get("normal_only", True))
        self.history = max(1, int(sidecar.get("history") or 1))
        arrays = allegro_right()
        unknown = [m for m in self.modules if m not in arrays]
        if unknown:
            raise ValueError(f"sidecar observation.modules: unknown modules {unknown}")
        counts = [arrays[m].num_taxels for m in self.modules]
        cop_method, cop_normal = deploy_estimator(sidecar, cop_method, cop_normal)
        self.cop_method = cop_method
        if cop_normal not in COP_NORMALS:
            raise ValueError(f"cop_normal: expected one of {COP_NORMALS}, got {cop_normal!r}")
        self.cop = MultiCoPModel([arrays[m] for m in self.modules], normal_only=False, method=cop_method)
        self.cop_normal = cop_normal
        if cop_normal == "surface":
            self._kinds = [MODULE_PLACEMENTS[m].kind for m in self.modules]
        self.gate = None
        if contact_gate and self.rep not in ("base", "taxel"):
            arr = [arrays[m] for m in self.modules]
            self.gate = ContactGate(arr) if gate_noise is None else ContactGate.for_noise(arr, gate_noise)
        single = ([f"q/{j}" for j in JOINT_NAMES] + [f"prev_action/{j}" for j in JOINT_NAMES]
                  + layout(self.rep, self.modules, counts))
        # training stacks observations exactly when an MLP runs on history > 1 (copskin.rl.runner)
        stacked = sidecar.get("arch") == "mlp" and self.history > 1
        if not stacked:
            self.history = 1
        self.layout = [f"t-{self.history - 1 - k}/{n}" for k in range(self.history) for n in single] \
            if stacked else single
        expected = list(obs["layout"])
        if self.layout != expected:
            n = max(len(self.layout), len(expected))
            pad = lambda names: names + [None] * (n - len(names))  # noqa: E731
            diff = next(i for i, (a, b) in enumerate(zip(pad(self.layout), pad(expected))) if a != b)
            raise ValueError(f"sidecar observation.layout: entry {diff} is {pad(expected)[diff]!r}, this build "
                             f"makes {pad(self.layout)[diff]!r}; the export does not match the training code "
                             "of this copskin")
        self._past: collections.deque = collections.deque(maxlen=self.history)

    @property
    def dim(self) -> int:
        return len(self.layout)

    def reset(self) -> None:
        self._past.clear()
        if self.gate is not None:
            self.gate.reset()

    def contact(self, module_forces: dict[str, np.ndarray]) -> np.ndarray:
        """The contact encoding from sensor-frame taxel forces ``{module: (N, 3)}``."""
        taxels = [torch.as_tensor(np.asarray(module_forces[m], np.float64)) for m in self.modules]
        if self.rep == "base":
            return np.zeros(0)
        if self.taxel_mask > 0:
            taxels = [mask_taxels(t, self.taxel_mask, self._mask_gen)[0] for t in taxels]
        if self.rep == "taxel":
            return encode("taxel", taxel_forces=taxels).numpy()
        if self.gate is not None:
            taxels = [torch.as_tensor(g) for g in self.gate([t.numpy() for t in taxels])]
        with torch.no_grad():
            cop = self.cop.taxels_to_cop(taxels)
        if self.normal_only and self.cop_normal == "surface":
            force = surface_normal_force(cop.force, cop.point, self._kinds)
        else:
            force = cop.normal_force() if self.normal_only else cop.force
        on = cop.active.unsqueeze(-1)
        res = CoPResult(force=torch.where(on, force, 0.0), point=torch.where(on, cop.point, 0.0),
                        normal=torch.zeros_like(force), active=cop.active)
        return encode(self.rep, res).numpy()

    def build(self, q: np.ndarray, prev_action: np.ndarray, module_forces: dict[str, np.ndarray]) -> np.ndarray:
        single = np.concatenate([np.asarray(q, np.float64), np.asarray(prev_action, np.float64),
                                 self.contact(module_forces)])
        if not self._past:
            self._past.extend([single] * self.history)
        else:
            self._past.append(single)
        return np.concatenate(list(self._past)).astype(np.float32)
