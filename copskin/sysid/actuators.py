"""``actuators.yaml``: identified actuator parameters, keyed by the gains they were found for.

The real hand runs its PD controller with gains ``P``, ``D`` (the paper: 3.0 / 0.1 for
insertion, 6.0 / 0.15 for balancing). Identification finds, for those gains, the simulated
per-joint stiffness ``kp``, damping ``kv`` and friction loss (optionally armature) that
reproduce the real motion. A task asks :func:`dynamics_for_gains` for its gains and gets the
identified :class:`~copskin.robot.dynamics.HandDynamics` when a file for those gains exists,
the nominal one (``HandDynamics(kp=P, kv=D)``) otherwise.

File layout (YAML, written atomically)::

    schema: copskin.actuators/1
    gains: {kp: 3.0, kv: 0.1}          # the real hand's P, D this file belongs to
    timestep: 0.005                    # sim timestep the values were identified at (s)
    joints: [index_0, ...]             # joints whose values were identified
    parameters: [kp, kv, frictionloss]
    dynamics: {kp: [16 values], kv: [...], torque_limit: [...], damping: [...],
               armature: [...], frictionloss: [...]}   # canonical joint order
    fit: {...}                         # how: status (accepted / rejected), method, RMS before/after, noise, ...

Search: :func:`find_actuator_file` looks through the given files and directories (every
``*.yaml`` / ``*.yml`` in a directory, sorted by name), or, when none are given, through the
entries of the environment variable ``COPSKIN_ACTUATORS`` (``os.pathsep``-separated); the
first actuator file whose gains equal the asked ones (relative tolerance ``1e-6``) wins.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import yaml

from copskin.robot.dynamics import HandDynamics
from copskin.robot.hand_data import JOINT_NAMES
from copskin.io.configs import plain
from copskin.io.files import atomic_write_text

__all__ = ["ActuatorFile", "save_actuators", "load_actuators", "find_actuator_file", "dynamics_for_gains",
           "SCHEMA", "ENV_VAR"]

SCHEMA = "copskin.actuators/1"
ENV_VAR = "COPSKIN_ACTUATORS"


@dataclass
class ActuatorFile:
    """An actuator file's contents: the gains ``kp``, ``kv`` (the real hand's P, D), the
    identified ``dynamics`` and where they came from."""

    kp: float
    kv: float
    dynamics: HandDynamics
    joints: tuple[str, ...] = ()
    parameters: tuple[str, ...] = ()
    timestep: float | None = None
    fit: dict = field(default_factory=dict)

    def matches(self, kp: float, kv: float, rtol: float = 1e-6) -> bool:
        return math.isclose(self.kp, kp, rel_tol=rtol, abs_tol=1e-12) and \
            math.isclose(self.kv, kv, rel_tol=rtol, abs_tol=1e-12)


def save_actuators(path, act: ActuatorFile) -> Path:
    """Write ``act`` to ``path`` (YAML, atomic); returns the path."""
    for name, g in (("kp", act.kp), ("kv", act.kv)):
        if not (math.isfinite(g) and g >= 0):
            raise ValueError(f"act.{name}: expected a finite gain >= 0, got {g}")
    dyn = act.dynamics.per_joint()  # validates shapes and values
    doc = {"schema": SCHEMA, "gains": {"kp": float(act.kp), "kv": float(act.kv)},
           "timestep": None if act.timestep is None else float(act.timestep),
           "joints": list(act.joints), "parameters": list(act.parameters),
           "joint_names": list(JOINT_NAMES),
           "dynamics": plain(dyn), "fit": plain(act.fit)}
    path = Path(path)
    atomic_write_text(path, yaml.safe_dump(doc, sort_keys=False))
    return path


def load_actuators(path) -> ActuatorFile:
    """Read and check an actuator file; raises ``ValueError`` naming what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"path: no such actuator file {path}")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise ValueError(f"{path}: expected an actuator file with schema {SCHEMA!r}")
    try:
        gains = doc["gains"]
        kp, kv = float(gains["kp"]), float(gains["kv"])
        dyn_d = doc["dynamics"]
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: expected gains {{kp, kv}} and dynamics; {exc}") from exc
    names = doc.get("joint_names", list(JOINT_NAMES))
    if list(names) != list(JOINT_NAMES):
        raise ValueError(f"{path}: joint_names {names} differ from the canonical order {list(JOINT_NAMES)}")
    known = set(asdict(HandDynamics()))
    bad = set(dyn_d) - known
    if bad:
        raise ValueError(f"{path}: unknown dynamics field(s) {sorted(bad)}; expected {sorted(known)}")
    dyn = HandDynamics(**{k: (np.asarray(v, dtype=np.float64) if isinstance(v, list) else v) for k, v in dyn_d.items()})
    try:
        dyn.per_joint()
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    bad_j = [j for j in doc.get("joints", []) if j not in JOINT_NAMES]
    if bad_j:
        raise ValueError(f"{path}: unknown joint(s) {bad_j}")
    ts = doc.get("timestep")
    return ActuatorFile(kp, kv, dyn, tuple(doc.get("joints", [])), tuple(doc.get("parameters", [])),
                        None if ts is None else float(ts), dict(doc.get("fit") or {}))


def _candidates(paths) -> list[tuple[Path, bool]]:
    """``(file, named explicitly)`` in search order."""
    if paths is None:
        env = os.environ.get(ENV_VAR, "")
        paths = [p for p in env.split(os.pathsep) if p]
    elif isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    out = []
    for p in map(Path, paths):
        if p.is_dir():
            out += [(f, False) for f in sorted(list(p.glob("*.yaml")) + list(p.glob("*.yml")))]
        elif p.is_file():
            out.append((p, True))
        else:
            raise ValueError(f"paths: {p} is neither an actuator file nor a directory")
    return out


def find_actuator_file(kp: float, kv: float, paths=None) -> Path | None:
    """The first actuator file for gains ``kp``, ``kv`` among ``paths`` (module docstring), or
    None. YAML files of other kinds in a directory are skipped; a broken actuator file raises;
    an explicitly named file for other gains, and any file of a rejected fit (``fit.status:
    rejected``, written by ``copskin sysid fit`` with the nominal parameters), are skipped with
    a warning."""
    for f, explicit in _candidates(paths):
        try:
            head = yaml.safe_load(f.read_text())
        except yaml.YAMLError:
            if explicit:
                raise ValueError(f"paths: {f} is not valid YAML")
            continue
        if not (isinstance(head, dict) and head.get("schema") == SCHEMA):
            if explicit:
                raise ValueError(f"paths: {f} is not an actuator file (schema {SCHEMA!r})")
            continue
        act = load_actuators(f)
        if act.matches(kp, kv) and act.fit.get("status") == "rejected":
            warnings.warn(f"actuator file {f} holds a rejected fit ({'; '.join(map(str, act.fit.get('rejected', [])))}"
                          "): skipped", stacklevel=2)
            continue
        if act.matches(kp, kv):
            return f
        if explicit:
            warnings.warn(f"actuator file {f} is for gains kp={act.kp}, kv={act.kv}, not kp={kp}, kv={kv}: "
                          "using the nominal actuators", stacklevel=2)
    return None


def dynamics_for_gains(kp: float, kv: float, paths=None) -> tuple[HandDynamics, Path | None]:
    """The actuator model for a task whose hand runs with gains ``kp``, ``kv``.

    Returns ``(dynamics, source)``: the identified dynamics of the first matching actuator
    file (:func:`find_actuator_file`) and its path, or ``(HandDynamics(kp=kp, kv=kv), None)``.
    """
    f = find_actuator_file(kp, kv, paths)
    if f is None:
        return HandDynamics(kp=float(kp), kv=float(kv)), None
    return load_actuators(f).dynamics, f
