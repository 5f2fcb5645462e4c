"""From a recording to the fixed quantities of the orientation fit.

Frames (rows of the recording) are sorted by the raw taxel force norms ``‖f_i‖`` — rotation
invariant, so this does not depend on the unknown rotations:

* **idle**: every taxel below ``idle_threshold`` (no contact);
* **contact**: some taxel above ``contact_threshold``; frames in between (when
  ``idle_threshold`` is set lower; by default it equals ``contact_threshold``, so there are
  none) are ambiguous and used for neither. The idle frames also measure the reading noise,
  so the default keeps them untruncated up to the contact threshold, which must clear the noise.

**Tare** (paper_spec "Decisions": torques on a real hand include gravity): the recorded ``tau``
is the actuators' torque ``τ = g(q) − Jᵀf`` at rest. Each contact frame's tare is the mean
torque of the (up to) ``tare_neighbors`` idle frames nearest in joint space, within
``tare_tolerance`` rad (max-norm), so ``τ_tared = τ − τ_tare ≈ −Jᵀ f``. A recording may give
``tau_tare`` directly instead. A contact frame with no idle frame near its pose is an error.

**CoP point** per contact frame, from the norms only: ``"gaussian"`` (default) the refined
estimator's closed-form fit of ``log ‖f_i‖`` to the spread model, projected on the taxel
surface — unbiased for a normal load; ``"paper"`` the paper's force-norm-weighted mean of the
active taxels. Then ``C_t = −J_Bᵀ R_BS`` at that point (:mod:`.kinematics`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import torch

from copskin.tactile.cop import DEFAULT_EPS, DEFAULT_SIGMA_PER_PITCH, CoPModel
from copskin.tactile.refined import gaussian_point
from copskin.tactile.spread import normal_equations, solve3, spread_model
from copskin.tactile.geometry import SensorArray
from copskin.tactile.surface import DELTA_PER_PITCH
from copskin.tactile.xela import allegro_right

from .dataset import CalibrationRecording
from .kinematics import ModuleKinematics
from .dead import check_dead, live_array, live_indices

#: a reading channel's idle median this many standard errors from zero is an offset to tare away
READING_OFFSET_Z = 5.0

__all__ = ["READING_OFFSET_Z", "FitProblem", "prepare", "tare_torques", "frame_classes", "cop_points", "POINT_METHODS", "check_channels",
           "torque_consistent_idle", "predict_torques"]

POINT_METHODS = ("gaussian", "paper")


@dataclass
class FitProblem:
    """Everything the fit needs, for the ``S`` contact frames (float64 tensors):
    ``forces_t (S, N, 3)`` raw taxel forces (taxel frames), ``active (S, N)`` taxels above
    ``ε``, ``points (S, 3)`` CoP points in ``S``, ``torque_maps (S, 4, 3)`` ``C_t``,
    ``tau (S, 4)`` tared torques, the module's :class:`SensorArray` (nominal rotations), the
    recording rows used (``rows``) and bookkeeping (frame counts). ``tare_group (S,)``: which
    tare each frame was tared with (frames averaged over the same idle frames share one, so
    share its error), ``tare_frames (G,)``: how many idle frames each tare averages (``None``
    when the recording gave ``tau_tare``)."""

    forces_t: torch.Tensor
    active: torch.Tensor
    points: torch.Tensor
    torque_maps: torch.Tensor
    tau: torch.Tensor
    array: SensorArray
    rows: np.ndarray
    counts: dict
    q: np.ndarray | None = None
    kinematics: object = None
    tare_group: np.ndarray | None = None
    tare_frames: np.ndarray | None = None
    dead: tuple = ()
    module_array: SensorArray | None = None

    @property
    def live(self) -> np.ndarray:
        """Module indices ``(L,)`` of the taxels the problem holds (all when none is dead)."""
        return live_indices((self.module_array or self.array).num_taxels, self.dead)

    @property
    def nominal_module_rotations(self) -> np.ndarray:
        """The whole module's nominal rotations ``(N, 3, 3)``, dead taxels included."""
        return (self.module_array or self.array).rotations_np

    def with_points(self, points: torch.Tensor) -> "FitProblem":
        """The same problem with other CoP points (torque maps recomputed from the hand model)."""
        C = self.kinematics.torque_maps(self.q, points.detach().numpy())
        return FitProblem(self.forces_t, self.active, points.detach().clone(), torch.from_numpy(C), self.tau,
                          self.array, self.rows, dict(self.counts), self.q, self.kinematics, self.tare_group,
                          self.tare_frames, self.dead, self.module_array)

    def refined_points(self, rotations: torch.Tensor, sigma: float, lam: float) -> torch.Tensor:
        """CoP points ``(S, 3)`` by the tactile core's refined estimator on the readings rotated
        into ``S`` with ``rotations (N, 3, 3)`` (sensor-frame Gauss–Newton fit of point and force)."""
        model = CoPModel(self.array, sigma=sigma, lam=lam, method="refined", learnable=False)
        f_s = torch.einsum("nij,tnj->tni", rotations.detach(), self.forces_t)
        with torch.no_grad():
            res = model.taxels_to_cop(f_s)
        return torch.where(res.active.unsqueeze(-1), res.point, self.points)

    @property
    def num_samples(self) -> int:
        return int(self.tau.shape[0])


def predict_torques(problem: FitProblem, rotations: torch.Tensor, sigma: torch.Tensor, lam: torch.Tensor,
                    gain: torch.Tensor, spread=None) -> torch.Tensor:
    """``τ̂ (S, 4)`` for rotations ``(N, 3, 3)``; ``spread``: ``None`` (compute the spread model),
    ``spread_model``'s output to reuse, ``"sum"`` (force-sum mapping) or a precomputed linear
    design matrix ``X (4S, 9N)`` of :func:`_design_matrix` (``τ̂ = g X vec(R)``)."""
    a = problem.array
    if isinstance(spread, torch.Tensor):  # the design matrix X (4S, 9N): τ̂ = g X vec(R)
        return gain * (spread @ rotations.reshape(-1)).reshape(problem.num_samples, 4)
    f_s = torch.einsum("nij,tnj->tni", rotations, problem.forces_t)
    if isinstance(spread, str) and spread == "sum":
        f = (f_s * problem.active.unsqueeze(-1)).sum(-2) * gain
        return torch.einsum("tkj,tj->tk", problem.torque_maps, f)
    if spread is None:
        pos, nrm = a.geometry(torch.float64)
        spread = spread_model(problem.points, pos, nrm, sigma.expand(problem.num_samples),
                              DELTA_PER_PITCH * a.pitch)
    w, b, n = spread
    ata, atb = normal_equations(w, b, n, problem.active.to(f_s.dtype), f_s, lam.expand(problem.num_samples))
    f = solve3(ata, atb) * gain
    return torch.einsum("tkj,tj->tk", problem.torque_maps, f)


def frame_classes(forces_t: np.ndarray, idle_threshold: float, contact_threshold: float):
    """``(idle (T,), contact (T,))`` bool masks from the largest taxel force norm per frame."""
    peak = np.linalg.norm(forces_t, axis=-1).max(axis=-1)
    return peak < idle_threshold, peak > contact_threshold


def tare_torques(rec: CalibrationRecording, rows: np.ndarray, idle: np.ndarray, tolerance: float = 0.02,
                 neighbors: int = 1000, groups: bool = False):
    """Tare torques ``(len(rows), 4)`` for the frames ``rows`` (see the module docstring). With
    ``groups``: also ``group (len(rows),)`` and ``frames (G,)``. Frames whose tares average
    (mostly) the same idle frames share the tare's error: the idle frames are clustered by pose
    (leader clustering, max-norm within ``tolerance`` of a cluster's first frame), a contact
    frame's group is the cluster of its nearest idle frame, and ``frames`` counts the idle frames
    a tare of that group averages, ``min(cluster size, neighbors)`` (both ``None`` for a
    recording's own ``tau_tare``)."""
    if rec.tau_tare is not None:
        return (rec.tau_tare[rows], None, None) if groups else rec.tau_tare[rows]
    idle_rows = np.nonzero(idle)[0]
    if len(idle_rows) == 0:
        raise ValueError(f"{rec.source}: no idle (contact-free) frames to tare the joint torques from; record "
                         f"the hand at rest at the calibration pose too, or give a 'tau_tare' dataset")
    qi = rec.q[idle_rows]
    out = np.empty((len(rows), 4))
    nearest = np.empty(len(rows), dtype=np.int64)
    for k, r in enumerate(rows):
        d = np.abs(qi - rec.q[r]).max(axis=1)
        order = np.argsort(d)[:neighbors]
        order = order[d[order] <= tolerance]
        if len(order) == 0:
            raise ValueError(f"{rec.source}: contact frame {int(r)} is {d.min():.4f} rad from the nearest idle "
                             f"frame (tolerance {tolerance} rad); no torque at the same pose without contact "
                             f"to tare it with")
        out[k] = rec.tau[idle_rows[order]].mean(axis=0)
        nearest[k] = order[0]
    if not groups:
        return out
    leaders: list = []
    cluster = np.empty(len(qi), dtype=np.int64)
    for j, qj in enumerate(qi):
        for c, lead in enumerate(leaders):
            if np.abs(qj - qi[lead]).max() <= tolerance:
                cluster[j] = c
                break
        else:
            cluster[j] = len(leaders)
            leaders.append(j)
    used, group = np.unique(cluster[nearest], return_inverse=True)
    sizes = np.bincount(cluster, minlength=len(leaders))[used]
    return out, group.astype(np.int64), np.minimum(sizes, int(neighbors)).astype(np.int64)


def check_channels(rec: CalibrationRecording, dead=()) -> None:
    """A dead or stuck channel is an error naming it: a joint torque ``tau[:, k]`` or a taxel
    axis ``taxel_forces[:, i, a]`` that takes one value over the whole recording (a
    disconnected sensor reads a constant, usually 0; any live channel carries noise). Before:
    a dead torque channel gave a fit with exit code 0 (issue 16). Taxels in ``dead`` (declared
    dead by the bring-up, e.g. ``hw check``'s list; the client reads them 0) are not checked."""
    names = list(rec.joint_names) if getattr(rec, "joint_names", None) else [f"joint {k}" for k in range(4)]
    for k in range(rec.tau.shape[1]):
        col = rec.tau[:, k]
        if np.ptp(col) == 0.0:
            raise ValueError(f"{rec.source}: torque channel tau[:, {k}] ({names[k]}) reads {col[0]:g} N·m in all "
                             f"{len(col)} frames: a dead or disconnected joint torque sensor; fix the channel "
                             f"or record again")
    flat = np.ptp(rec.taxel_forces, axis=0) == 0.0  # (N, 3)
    flat[list(dead)] = False
    if flat.any():
        i, ax = (int(v) for v in np.argwhere(flat)[0])
        raise ValueError(f"{rec.source}: reading channel taxel_forces[:, {i}, {'xyz'[ax]}] (taxel {i}, axis "
                         f"{'xyz'[ax]}) reads {rec.taxel_forces[0, i, ax]:g} N in all frames"
                         f" ({int(flat.sum())} such channels): a dead taxel; fix it or record again, or declare "
                         f"it dead (calibrate fit --dead {i} or --skin with hw check's file) to fit the others")


def torque_consistent_idle(rec: CalibrationRecording, idle: np.ndarray, tolerance: float = 0.02,
                           threshold: float = 4.0) -> np.ndarray:
    """The idle frames whose torques agree with the other idle frames of their pose.

    A contact too weak (or too far from the taxels) to show in the readings still loads the
    joints: counted as idle it biases the tare and inflates the measured noise (a recording
    with 0.05–0.5 N contacts on an insensitive spot: 2 → 27 mN·m, issue 16). Idle frames are
    clustered by pose (leader clustering, max-norm ``tolerance`` rad); per cluster ``c`` the
    median torque ``m_c``; per joint the robust scale ``s_k = 1.4826 · median |τ_k − m_c,k|``
    over all idle frames (MAD; a minority of outliers does not move it). A frame is kept when
    ``|τ_k − m_c,k| ≤ threshold · s_k`` for every joint; medians and scales are re-estimated from
    the kept frames until the set settles (a third of the frames may be weak contacts). At 4
    robust std a Gaussian idle frame is dropped with probability ≈ 2.5e-4 (four joints).
    Returns the new idle mask ``(T,)``."""
    rows = np.nonzero(idle)[0]
    if len(rows) < 10:
        return idle
    qi, ti = rec.q[rows], rec.tau[rows]
    leaders: list = []
    cluster = np.empty(len(rows), dtype=np.int64)
    for j, qj in enumerate(qi):
        for c, lead in enumerate(leaders):
            if np.abs(qj - qi[lead]).max() <= tolerance:
                cluster[j] = c
                break
        else:
            cluster[j] = len(leaders)
            leaders.append(j)
    keep = np.ones(len(rows), dtype=bool)
    for _ in range(10):  # re-estimated from the frames kept until it settles
        med = np.stack([np.median(ti[keep & (cluster == c)], axis=0) if (keep & (cluster == c)).any()
                        else np.median(ti[cluster == c], axis=0) for c in range(len(leaders))])
        dev = np.abs(ti - med[cluster])
        scale = np.maximum(1.4826 * np.median(dev[keep], axis=0), 1e-9)
        new = (dev <= threshold * scale).all(axis=1)
        if (new == keep).all():
            break
        keep = new
    out = np.zeros_like(idle)
    out[rows[keep]] = True
    return out


def _idle_noise(rec: CalibrationRecording, idle: np.ndarray, tolerance: float) -> float | None:
    """RMS (N·m) of idle frames' torques about their tare: the torque noise floor the fit can
    reach (slightly low: a frame is among its own tare neighbours). None with < 10 idle frames."""
    rows = np.nonzero(idle)[0]
    if len(rows) < 10 or rec.tau_tare is not None:
        return None
    dev = rec.tau[rows] - tare_torques(rec, rows, idle, tolerance, neighbors=10)
    return float(np.sqrt((dev ** 2).mean() * 10.0 / 9.0))


def _idle_taxel_std(rec: CalibrationRecording, idle: np.ndarray) -> float | None:
    """Reading noise (N, per axis): RMS of the idle frames' readings about each taxel axis's
    mean over them (the tare offsets). None with < 10 idle frames."""
    rows = np.nonzero(idle)[0]
    if len(rows) < 10:
        return None
    f = rec.taxel_forces[rows]
    dev = f - f.mean(axis=0, keepdims=True)
    return float(np.sqrt((dev ** 2).mean() * len(rows) / (len(rows) - 1)))


def cop_points(forces_t: torch.Tensor, array: SensorArray, eps: float, sigma: float,
               method: str = "gaussian") -> tuple[torch.Tensor, torch.Tensor]:
    """Rotation-invariant CoP points ``(S, 3)`` and active masks ``(S, N)`` (see module doc)."""
    if method not in POINT_METHODS:
        raise ValueError(f"point method: expected one of {POINT_METHODS}, got {method!r}")
    fn = forces_t.norm(dim=-1)
    act = (fn > eps).to(forces_t.dtype)
    pos = array.positions.to(forces_t)
    wt = fn * act
    if method == "paper":
        return wt @ pos / wt.sum(-1, keepdim=True).clamp_min(1e-12), act > 0
    peak = wt.argmax(-1)
    p0 = pos[peak]
    sig = torch.full(fn.shape[:-1], sigma, dtype=forces_t.dtype)
    surf = (pos, array.normals.to(forces_t), array.pitch, array.shape_operators.to(forces_t))
    return gaussian_point(p0, pos, fn, act, sig, surf), act > 0


def prepare(rec: CalibrationRecording, array: SensorArray | None = None, *, eps: float = DEFAULT_EPS,
            idle_threshold: float | None = None, contact_threshold: float = 0.05,
            point: str = "gaussian", sigma: float | None = None, tare_tolerance: float = 0.02,
            min_contacts: int = 20, kinematics=None, tare_readings: bool | str = "auto", dead=()) -> FitProblem:
    """Select, tare and precompute (see the module docstring). ``array``: the module's nominal
    geometry (default ``copskin.tactile.xela.allegro_right()[rec.module]``). A dead or constant
    channel is an error (:func:`check_channels`); idle frames are those quiet in the readings
    *and* consistent in the torques (:func:`torque_consistent_idle`); ``tare_readings``: subtract
    each taxel axis's median over the idle frames from all readings (offsets left by the sensor's
    own tare): ``True``, ``False``, or ``"auto"`` (default) — only when some channel's idle
    median is more than :data:`READING_OFFSET_Z` times its own standard error
    (``1.2533 · 1.4826 · MAD / √n``) from zero, since for readings already tared at the sensor it
    would only add that error, common to every frame. A 5 mN offset per axis at 5 mN noise took
    the default fit on the project's elastic layer from 0.3° to 25° median error (issue 16).

    ``dead``: module indices of taxels known dead (``copskin hw check`` finds them; the client
    masks them to 0). They are left out of everything — the frame classes, the reading tare,
    the CoP points, the fit — as if the module had no taxel there (:func:`.dead.live_array`: the
    module's geometry without them, its pitch and surface curvature kept); the problem's
    ``array`` is the live taxels', ``module_array`` the whole module's, ``dead`` the indices
    (:func:`.dead.expand_result` puts the fit back on the whole module, dead taxels nominal and
    flagged). A constant channel of a taxel *not* declared dead stays an error."""
    rec.validate()
    array = array if array is not None else allegro_right()[rec.module]
    if array.num_taxels != rec.num_taxels:
        raise ValueError(f"array: {array.num_taxels} taxels, but {rec.source} has {rec.num_taxels}")
    dead = check_dead(dead, array.num_taxels, rec.module)
    module_array = None
    if dead:
        check_channels(rec, dead)
        module_array, array = array, live_array(array, dead)
        rec = rec.__class__(**{**rec.__dict__, "taxel_forces": rec.taxel_forces[:, live_indices(module_array.num_taxels, dead)]})
    idle_threshold = contact_threshold if idle_threshold is None else idle_threshold
    if not contact_threshold >= idle_threshold:
        raise ValueError(f"contact_threshold ({contact_threshold} N) must be >= idle_threshold ({idle_threshold} N)")
    idle, contact = frame_classes(rec.taxel_forces, idle_threshold, contact_threshold)
    if not contact.any():
        raise ValueError(f"{rec.source}: no frame has a taxel force above {contact_threshold} N; the recording "
                         f"holds no contact to calibrate from")
    if not dead:
        check_channels(rec)
    idle_by_readings = int(idle.sum())
    idle = torque_consistent_idle(rec, idle, tare_tolerance)
    offsets, offset_z = None, None
    if tare_readings and idle.sum() >= 10:
        # the readings' own tare: offsets left after the sensor's tare (drift) read in every frame
        med = np.median(rec.taxel_forces[idle], axis=0)
        spread = 1.4826 * np.median(np.abs(rec.taxel_forces[idle] - med), axis=0)
        offset_z = float(np.max(np.abs(med) / np.maximum(1.2533 * spread / np.sqrt(idle.sum()), 1e-12)))
        if tare_readings is True or offset_z > READING_OFFSET_Z:
            offsets = med
            rec = rec.__class__(**{**rec.__dict__, "taxel_forces": rec.taxel_forces - offsets})
    rows = np.nonzero(contact)[0]
    if len(rows) == 0:
        raise ValueError(f"{rec.source}: no frame has a taxel force above {contact_threshold} N; the recording "
                         f"holds no contact to calibrate from")
    if len(rows) < min_contacts:
        raise ValueError(f"{rec.source}: only {len(rows)} contact frames (need >= {min_contacts}); record "
                         f"more contacts")
    tare, tare_group, tare_frames = tare_torques(rec, rows, idle, tare_tolerance, groups=True)
    tau = rec.tau[rows] - tare
    f_t = torch.from_numpy(rec.taxel_forces[rows].copy())
    sigma = DEFAULT_SIGMA_PER_PITCH * array.pitch if sigma is None else sigma
    pts, act = cop_points(f_t, array, eps, sigma, point)
    kin = kinematics if kinematics is not None else ModuleKinematics(rec.module)
    C = kin.torque_maps(rec.q[rows], pts.numpy())
    # identifiability: contacts that all land within one pitch cannot separate the taxels
    spread = float(np.linalg.norm(pts.numpy() - pts.numpy().mean(0), axis=1).max())
    if spread < 0.5 * array.pitch:
        warnings.warn(f"{rec.source}: all {len(rows)} contacts lie within {spread * 1e3:.2f} mm of one point; "
                      f"only the taxels there are excited and the others will be flagged", stacklevel=2)
    counts = dict(frames=rec.num_frames, contact=int(len(rows)), idle=int(idle.sum()),
                  idle_rejected_by_torque=idle_by_readings - int(idle.sum()),
                  reading_offset_max_N=None if offsets is None else float(np.abs(offsets).max()),
                  reading_offset_z=offset_z,
                  ambiguous=int(rec.num_frames - len(rows) - idle.sum()), contact_spread_mm=spread * 1e3,
                  dead_taxels=list(dead),
                  idle_tau_rms=_idle_noise(rec, idle, tare_tolerance), idle_taxel_std=_idle_taxel_std(rec, idle))
    return FitProblem(forces_t=f_t, active=act, points=pts, torque_maps=torch.from_numpy(C),
                      tau=torch.from_numpy(tau), array=array, rows=rows, counts=counts, q=rec.q[rows].copy(),
                      kinematics=kin, tare_group=tare_group, tare_frames=tare_frames, dead=dead,
                      module_array=module_array)
