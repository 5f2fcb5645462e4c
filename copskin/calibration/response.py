"""An elastic-layer taxel response: the simulated readings the calibration is tested on.

The calibration fits taxel rotations through the CoP mapping of :mod:`copskin.tactile.cop`.
Testing it on readings made by that same mapping (``cop_to_taxels``) would be an inverse
crime, so simulated taxel readings come from an independent physical model instead
(paper_spec "Decisions"):

* the skin is an elastic layer of thickness ``h`` (``depth_per_pitch · pitch``) over the taxels; taxel ``i``
  senses the traction through a square element of side ``pitch`` (``area_scale · pitch``)
  centred ``h`` below its surface point, ``q = p_i + h n_i`` (``n_i`` inward), in the plane
  ⟂ ``n_i``;
* a contact force ``F`` at surface point ``c`` produces, at a point ``q = c + d`` of a plane
  with normal ``n``, ``h = d·n`` below the surface, the traction (N/m²) of one of two kernels:

  - ``kind="kernel"`` (default): the load spreads with the Boussinesq normal-stress kernel of
    an elastic half-space and keeps its direction, ``t(d) = κ(d) F`` with
    ``κ = 3 h³ / (2π ‖d‖⁵)`` (``∫ κ dA = 1``): a heavier-tailed spread than the mapping's
    Gaussian, no radial tilt of the normal load, integrated over areas;
  - ``kind="boussinesq"``: the full Boussinesq (normal) and Cerruti (tangential) point
    solutions, which on such planes take one form for any load direction and Poisson ratio,
    ``t(d) = 3 h (F·d) d / (2π ‖d‖⁵)``; a tangential load then also loads the taxels ahead of
    it in compression and those behind in tension. Much further from the CoP mapping's
    spread model (a stress test, see docs/calibration.md);

  both transmit the full load, ``∫ t dA = F`` over the whole plane;
* the load is spread over a contact disc of radius ``contact_radius`` around ``c`` (Hertz
  weights ``∝ sqrt(1 − r²/a²)`` at the centre and a ring of six points);
* ``f_i = Σ_k t(q_ik − c_j) ω_j ΔA_k`` over an ``quad × quad`` midpoint grid of the element.

Everything is in the sensor frame ``S`` (m, N); the result is the taxel force in ``S``
``(..., N, 3)``; :func:`copskin.tactile.cop.sensor_to_taxel` turns it into raw readings in
the (true) taxel frames. Forces act on the link, as everywhere in copskin.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch

from copskin.tactile.geometry import SensorArray, frame_from_normal

__all__ = ["ElasticLayer", "elastic_taxel_forces", "KINDS"]

KINDS = ("kernel", "boussinesq")


@dataclass
class ElasticLayer:
    """Parameters of the elastic-layer response (SI units).

    Args:
        depth_per_pitch: layer thickness ``h`` above the sensing elements, in array pitches.
            1.25: a normal press centred on a patch taxel then loads its four neighbours at
            ≈ 40 % and the diagonal ones at ≈ 19 % of that taxel (the mapping's default
            σ = 0.75 pitch gives 41 % and 17 %), so the spread is comparable while the kernel
            (algebraic tail, areas, contact disc, no radial tilt) is not the mapping's.
        area_scale: side of a taxel's sensing element as a fraction of the array pitch.
        contact_radius: radius of the contact disc the load is spread over (m).
        quad: quadrature points per side of a sensing element.
        kind: ``"kernel"`` or ``"boussinesq"`` (module docstring).
        press_calibrated: express readings in the units a per-taxel press calibration gives:
            one scale per array such that a 1 N normal press centred on a taxel reads, on
            average over the taxels, 1 N on that taxel (hardware.md: the count→newton gain is
            set at bring-up). Otherwise the readings are the raw transmitted traction
            (``Σ_i f_i ≈ F`` for a press in the middle of the array).
    """

    depth_per_pitch: float = 1.25
    area_scale: float = 1.0
    contact_radius: float = 1.0e-3
    quad: int = 4
    kind: str = "kernel"
    press_calibrated: bool = True

    def validate(self) -> None:
        for name in ("depth_per_pitch", "area_scale"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"ElasticLayer {name}: expected a positive finite value, got {v}")
        if not (self.contact_radius >= 0 and math.isfinite(self.contact_radius)):
            raise ValueError(f"ElasticLayer contact_radius: expected >= 0 m, got {self.contact_radius}")
        if self.kind not in KINDS:
            raise ValueError(f"ElasticLayer kind: expected one of {KINDS}, got {self.kind!r}")
        if int(self.quad) < 1:
            raise ValueError(f"ElasticLayer quad: expected >= 1 point per side, got {self.quad}")

    def to_dict(self) -> dict:
        return asdict(self)


#: (id(array), tensor versions, layer geometry, dtype) -> (array, element points): the points
#: depend only on the array's geometry and the layer, and building them (a frame per taxel)
#: costs more than the kernel integral itself
_ELEMENT_CACHE: dict = {}


def _element_points(array: SensorArray, layer: ElasticLayer, dtype) -> tuple[torch.Tensor, torch.Tensor, float]:
    """Quadrature points ``(N, Q, 3)`` of the sensing elements, their plane normals ``(N, 3)``
    and the area per point (m²); cached per array geometry and layer (a tensor changed in
    place gets new points)."""
    pos, nrm = array.positions, array.normals
    key = (id(array), pos._version, nrm._version, pos.data_ptr(), nrm.data_ptr(), float(layer.area_scale),
           float(layer.depth_per_pitch), int(layer.quad), dtype)
    hit = _ELEMENT_CACHE.get(key)
    if hit is not None and hit[0] is array:
        return hit[1]
    out = _element_points_uncached(array, layer, dtype)
    if len(_ELEMENT_CACHE) > 256:
        _ELEMENT_CACHE.clear()
    _ELEMENT_CACHE[key] = (array, out)
    return out


def _element_points_uncached(array: SensorArray, layer: ElasticLayer, dtype):
    side = layer.area_scale * array.pitch
    k = int(layer.quad)
    u = (torch.arange(k, dtype=dtype) + 0.5) / k * side - 0.5 * side
    uu, vv = torch.meshgrid(u, u, indexing="ij")
    offs = torch.stack([uu.reshape(-1), vv.reshape(-1)], -1)  # (Q, 2)
    pos = array.positions.to(dtype)
    nrm = array.normals.to(dtype)
    frames = torch.stack([torch.from_numpy(frame_from_normal(n)).to(dtype) for n in array.normals_np])
    t1, t2 = frames[:, :, 0], frames[:, :, 1]  # tangent axes of each taxel (N, 3)
    centre = pos + layer.depth_per_pitch * array.pitch * nrm
    pts = centre[:, None, :] + offs[None, :, :1] * t1[:, None, :] + offs[None, :, 1:] * t2[:, None, :]
    return pts, nrm, (side / k) ** 2


def _contact_points(point: torch.Tensor, normal: torch.Tensor, radius: float):
    """Load points ``(..., 7, 3)`` on the contact disc and their weights ``(7,)`` (sum 1)."""
    dtype = point.dtype
    if radius <= 0:
        return point.unsqueeze(-2), torch.ones(1, dtype=dtype)
    ref = torch.zeros_like(normal)
    ref[..., 0] = 1.0
    alt = torch.zeros_like(normal)
    alt[..., 1] = 1.0
    ref = torch.where(normal[..., :1].abs() < 0.9, ref, alt)
    t1 = ref - normal * (normal * ref).sum(-1, keepdim=True)
    t1 = t1 / t1.norm(dim=-1, keepdim=True)
    t2 = torch.linalg.cross(normal, t1)
    ang = torch.arange(6, dtype=dtype) * (math.pi / 3)
    r = 0.6 * radius
    ring = r * (torch.cos(ang)[:, None] * t1.unsqueeze(-2) + torch.sin(ang)[:, None] * t2.unsqueeze(-2))
    pts = torch.cat([point.unsqueeze(-2), point.unsqueeze(-2) + ring], -2)
    # Hertz pressure sqrt(1 - r²/a²): centre 1, ring 0.8, ring area ≈ 6× a centre cell
    w = torch.tensor([1.0] + [0.8] * 6, dtype=dtype)
    return pts, w / w.sum()


def elastic_taxel_forces(force: torch.Tensor, point: torch.Tensor, normal: torch.Tensor,
                         array: SensorArray, layer: ElasticLayer | None = None,
                         chunk: int = 512) -> torch.Tensor:
    """Taxel forces ``(..., N, 3)`` in ``S`` for contact forces ``force (..., 3)`` (on the
    link) at surface points ``point (..., 3)`` with inward surface normals ``normal (..., 3)``
    (the contact disc lies in the plane ⟂ ``normal``). See the module docstring."""
    layer = layer or ElasticLayer()
    layer.validate()
    for name, x in (("force", force), ("point", point), ("normal", normal)):
        if not isinstance(x, torch.Tensor) or x.shape[-1:] != (3,):
            raise ValueError(f"elastic_taxel_forces {name}: expected a tensor (..., 3)")
        if not bool(torch.isfinite(x).all()):
            raise ValueError(f"elastic_taxel_forces {name}: contains NaN or Inf")
    scale = press_scale(array, layer) if layer.press_calibrated else 1.0
    batch = torch.broadcast_shapes(force.shape[:-1], point.shape[:-1], normal.shape[:-1])
    dtype = force.dtype
    f = force.expand(*batch, 3).reshape(-1, 3)
    p = point.expand(*batch, 3).reshape(-1, 3).to(dtype)
    n = normal.expand(*batch, 3).reshape(-1, 3).to(dtype)
    n = n / n.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    q, nq, da = _element_points(array, layer, dtype)  # (N, Q, 3), (N, 3)
    out = []
    for s in range(0, f.shape[0], chunk):
        c, wc = _contact_points(p[s:s + chunk], n[s:s + chunk], layer.contact_radius)  # (B, C, 3)
        d = q[None, :, :, None, :] - c[:, None, None, :, :]  # (B, N, Q, C, 3)
        r2 = (d * d).sum(-1)
        dn = (d * nq[None, :, None, None, :]).sum(-1).clamp_min(0.0)  # load above the plane only
        fb = f[s:s + chunk, None, None, None, :]
        if layer.kind == "kernel":
            k = 3.0 * dn ** 3 / (2.0 * math.pi * r2.clamp_min(1e-18) ** 2.5)
            t = (k * wc).unsqueeze(-1) * fb  # (B, N, Q, C, 3)
        else:
            fd = (d * fb).sum(-1)
            k = 3.0 * dn * fd / (2.0 * math.pi * r2.clamp_min(1e-18) ** 2.5)
            t = (k * wc).unsqueeze(-1) * d
        out.append(t.sum((2, 3)) * da)
    return scale * torch.cat(out).reshape(*batch, array.num_taxels, 3)


def press_scale(array: SensorArray, layer: ElasticLayer) -> float:
    """``1 / mean_i ‖f_i‖`` for 1 N normal presses centred on each taxel ``i`` (raw model)."""
    raw = ElasticLayer(**{**layer.to_dict(), "press_calibrated": False})
    f = elastic_taxel_forces(array.normals, array.positions, array.normals, array, raw)  # (N, N, 3)
    self_resp = f[torch.arange(array.num_taxels), torch.arange(array.num_taxels)].norm(dim=-1)
    return float(1.0 / self_resp.mean())
