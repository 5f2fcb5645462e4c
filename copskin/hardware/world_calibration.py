"""A calibration recording made through the emulated world's skin (``calibrate collect --world emulator``).

The presses are :func:`copskin.calibration.collect.collect`'s (the hand with gravity on, one
finger held at a calibration pose, a force probe pushed onto the module until it rests, 10 %
idle frames; its own reading model is not used). What the bring-up reads of them is the
world's, as on hardware:

* **the hold** (``hold="world"``): the finger's servos are the world hand's at the session's
  gains ``kp``, ``kv`` (default collect's stiff hold, 200 / 2; real.yaml: kp ×0.85, kv ×1.3 and
  the nominal friction loss ×2, 0.02 N·m: a joint stuck by friction takes up to that much of
  the contact torque, so the servo torque is not ``Jᵀ f``); ``hold="stiff"``: collect's own
  hold without friction, which isolates the skin. At the task gains (3.0 / 0.1) the soft finger
  does not bring the probe to rest within collect's settling time (95 % of the presses were
  rejected), so a session holds the finger stiffer. Torques are the servos' (``actuator_force``, gravity included) plus collect's
  ``tau_noise`` (the world has no torque-sensor model of its own).
* **the skin**: each press's contact (MuJoCo's netforce sensor of the module: force with
  shear, point) → :class:`~.world.WorldSkin` (the elastic response, the true rotations, gains,
  offsets, noise, dead taxels and temperature drift of ``real.yaml``) → raw counts, sent one
  frame per press at the collection rate (20 Hz) after ``tare_s`` of untouched skin;
* **the client**: each frame encoded as the XELA server sends it (``encode_whole``) and read
  back by the client's own code (``parse_frame`` → :class:`~.tare.TareWindow` over the idle
  start → :class:`~.decoder.XelaDecoder` with the bring-up's calibration file: ``nominal``
  gains and signs, or the world's ``truth``, or a ``copskin hw check`` file); the WebSocket
  transport itself is skipped (it moves bytes, it changes none);
* **the recording**: the module's taxel-frame forces (what ``calibrate export`` takes from a
  hardware log), the finger's ``q`` and ``tau``, ``time``.

The world's true taxel rotations of the module (:meth:`~.world.WorldSkin.true_calibration`)
are what ``calibrate fit`` should find.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .world_config import WorldConfig

__all__ = ["collect_through_world", "HOLDS"]

HOLDS = ("world", "stiff")


class _Contact:
    """A one-module :class:`~copskin.sim.contact.SimContact` stand-in (unbatched)."""

    def __init__(self, force, point, normal, active):
        self.force, self.point, self.normal = force[None], point[None], normal[None]
        self.active = np.array([bool(active)])


def collect_through_world(cfg, world: WorldConfig, calibration=None, hold: str = "world", kp: float | None = None,
                          kv: float | None = None, tare_s: float = 1.0, trial: int = 0, progress=None):
    """``(recording, true_rotations (N, 3, 3), info)`` (module docstring).

    Args:
        cfg: the presses (:class:`~copskin.calibration.collect.CollectConfig`; its ``kp``,
            ``kv``, ``frictionloss`` are replaced by the world's servos when ``hold="world"``;
            ``response``, ``taxel_noise`` and ``max_offset_deg`` are not used).
        world: the world (``real.yaml``).
        calibration: the client's :class:`~.calibration.XelaCalibration` (default nominal).
        hold: ``"world"`` or ``"stiff"``.
        kp, kv: the session's gains (``hold="world"``; default ``cfg.kp``, ``cfg.kv``).
        tare_s: seconds of untouched skin before the presses (the client's tare window).
        trial: the skin's noise draw.
    """
    from copskin.calibration.collect import collect
    from copskin.calibration.dataset import CalibrationRecording, finger_of_module
    from copskin.robot.dynamics import HandDynamics
    from copskin.robot.hand_data import MODULE_PLACEMENTS
    from copskin.robot.pads import pad_normals

    from .calibration import XelaCalibration
    from .decoder import XelaDecoder
    from .protocol import encode_whole, parse_frame
    from .tare import TareWindow
    from .world import WorldSkin

    world.validate()
    if hold not in HOLDS:
        raise ValueError(f"hold: expected one of {HOLDS}, got {hold!r}")
    if not (tare_s > 0 and np.isfinite(tare_s)):
        raise ValueError(f"tare_s: expected seconds > 0, got {tare_s}")
    if hold == "world":
        a = world.actuators
        kp, kv = float(cfg.kp if kp is None else kp), float(cfg.kv if kv is None else kv)
        nom = HandDynamics(kp=kp, kv=kv)
        cfg = replace(cfg, kp=kp * a.kp_scale, kv=kv * a.kv_scale,
                      frictionloss=float(nom.frictionloss) * a.frictionloss_scale)
    res = collect(cfg, progress=progress)
    rec0 = res.recording
    module = cfg.module
    skin = WorldSkin(world, [module], trial=trial)
    layout = skin.layout
    sl = layout.slice(module)
    cal = XelaCalibration.nominal_for(layout) if calibration is None else calibration
    dec = XelaDecoder(cal)
    rate = float(cfg.rate)
    n_tare = max(1, int(round(tare_s * rate)))
    kind = MODULE_PLACEMENTS[module].kind
    zero = np.zeros((layout.num_taxels, 3))
    window = TareWindow(layout, n_tare)
    seq = 0

    def frame(forces_s, t):
        nonlocal seq
        seq += 1
        temp = np.full(layout.num_taxels, skin.temperature(t))
        counts = skin.response.counts(forces_s, temp=temp)[0]
        return parse_frame(encode_whole(seq, 1.7e9 + t, counts, layout, temp_k=temp), layout)

    for i in range(n_tare):  # the untouched skin: the client's tare
        raw = frame(zero, i / rate)
        window.add(raw.counts, raw.valid, raw.temp)
    dec.set_offset(*window.result(dec.offset))
    T = rec0.num_frames
    readings = np.zeros((T, sl.stop - sl.start, 3))
    time = tare_s + np.arange(T) / rate
    normals = pad_normals(kind, res.point_s)
    for k in range(T):
        on = bool(np.linalg.norm(res.force_s[k]) > 0)
        f = skin.forces(_Contact(res.force_s[k], res.point_s[k], normals[k], on)) if on else zero
        raw = frame(f, time[k])
        readings[k] = dec.decode(raw, time[k]).forces_t[sl]
    truth = WorldSkin.true_calibration(world, layout)
    rec = CalibrationRecording(q=rec0.q, tau=rec0.tau, taxel_forces=readings, time=time, module=module,
                               finger=finger_of_module(module),
                               attrs={"source": "copskin calibrate collect --world emulator", "world": world.name,
                                      "hold": hold}).validate()
    dead = np.flatnonzero(truth.masked[sl])
    info = {"hold": hold, "kp": cfg.kp, "kv": cfg.kv, "frictionloss": cfg.frictionloss, "rejected": res.rejected,
            "tare_frames": n_tare, "dead_taxels": dead.tolist(), "tau_noise": cfg.tau_noise,
            "calibration_nominal": bool(cal.nominal)}
    return rec, truth.rotations[sl].copy(), info
