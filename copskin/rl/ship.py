"""Ship a trained policy into the repository: ``policies/<task>/<obs>/`` (paper_spec Decisions).

``python -m copskin.cli.tools.ship RUN OUT [--checkpoint CKPT]`` (:func:`ship`) writes, through
a temporary directory renamed into place:

- the export of ``copskin export`` (``policy.pt``, ``policy.onnx``, ``policy.yaml`` — the
  sidecar ``copskin deploy --policy OUT/policy.onnx`` reads — and ``parity.json``);
- ``run.yaml``, ``task.yaml`` and the checkpoint ``model_<k>.pt`` without its optimizer state
  (the actor — or the distilled student and its teacher — and the critic when there is one),
  so ``OUT`` is itself a run directory: ``copskin eval OUT`` and ``copskin analyze ... OUT``
  run on it without training;
- ``eval/`` of the run (results of ``copskin eval``, the training check) when present.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import torch

from .export import export_run, replace_dir
from .runner import latest_checkpoint

__all__ = ["ship"]

#: checkpoint entries kept in a shipped policy (the optimizer and RND states are dropped)
KEEP = ("actor_state_dict", "critic_state_dict", "student_state_dict", "teacher_state_dict", "iter", "env_steps",
        "wall_s", "infos")


def ship(run_dir, out, checkpoint=None) -> dict:
    """Ship ``run_dir`` (its newest checkpoint, or ``checkpoint``) to ``out`` (module docstring);
    returns ``{"dir", "checkpoint", "files", "bytes"}``."""
    run_dir, out = Path(run_dir), Path(out)
    if not (run_dir / "run.yaml").is_file():
        raise ValueError(f"ship RUN {run_dir}: expected a run directory with run.yaml")
    ckpt = Path(checkpoint) if checkpoint is not None else latest_checkpoint(run_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=out.name + ".", dir=out.parent))
    try:
        export_run(run_dir, out=tmp / "export", checkpoint=ckpt)
        for p in (tmp / "export").iterdir():
            p.rename(tmp / p.name)
        (tmp / "export").rmdir()
        for name in ("run.yaml", "task.yaml"):
            shutil.copy2(run_dir / name, tmp / name)
        d = torch.load(ckpt, map_location="cpu", weights_only=False)
        slim = {k: v for k, v in d.items() if k in KEEP}
        torch.save(slim, tmp / ckpt.name)
        if (run_dir / "eval").is_dir():
            shutil.copytree(run_dir / "eval", tmp / "eval")
        replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    return {"dir": out, "checkpoint": ckpt.name, "files": files,
            "bytes": sum((out / f).stat().st_size for f in files)}
