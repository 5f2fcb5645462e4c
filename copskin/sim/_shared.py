"""What the physics backends share (:mod:`.backend`, :mod:`.mirror`, :mod:`.warp_backend`):
the forward stages, the model fields ``mj_setConst`` reads, and the simulation-index check."""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["STAGES"]

STAGES = ("none", "pos", "vel", "acc")
# fields whose values mj_setConst reads (derived constants must follow them)
_SETCONST_FIELDS = {"body_mass", "body_inertia", "body_ipos", "body_iquat", "dof_armature", "body_pos",
                    "body_quat", "jnt_pos", "geom_size", "qpos0", "qpos_spring"}


def _ids_np(ids, n: int) -> np.ndarray | None:
    if ids is None:
        return None
    if isinstance(ids, torch.Tensor):
        if ids.dtype == torch.bool:
            ids = ids.nonzero().flatten()
        ids = ids.cpu().numpy()
    a = np.asarray(ids, dtype=np.int64).reshape(-1)
    if a.size and (a.min() < 0 or a.max() >= n):
        raise ValueError(f"ids: expected simulation indices in [0, {n}), got {a.min()}..{a.max()}")
    return a
