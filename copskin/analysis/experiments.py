"""The two latent analyses of a trained run, end to end (paper §5, ``paper_spec.md`` §G).

:func:`run_probe` — linear probing: collect ``train`` (1000) and ``test`` (100) trajectories of
``seconds`` (5 s) with the deterministic policy (:mod:`.collect`), fit a ridge probe from the
latent to the ball's x/y position and velocity on the training set (ridge strength by
trajectory-wise cross-validation, :mod:`.probe`), score RMSE and r² on the test set, and plot
predicted against true state over one test rollout (by default the longest one).

:func:`run_mass` — latent clusters by ball mass: collect ``trajectories`` (100) per fixed ball
mass (50, 150, 250 g), PCA of every alive latent, the scatter of the first two components at
several times coloured by mass, and the silhouette coefficient of the mass grouping over time
(:mod:`.clusters`), computed in the full latent space and in the 2-D PCA plane.

Outputs (default ``RUN/analysis/``), each written atomically:

=========================  ===============================================================
``probe.yaml``             the :class:`ProbeAnalysis` config
``latents_train.npz``      the training / test :class:`~copskin.analysis.latents.LatentSet`
``latents_test.npz``
``probe.json`` ``.md``     RMSE and r² per state, the chosen α, sample counts, paper values
``probe.png``              predicted vs true state over one test rollout
``mass.yaml``              the :class:`MassAnalysis` config
``latents_mass.npz``       the trajectories of every mass (``labels`` = the simulated mass)
``mass.json``              silhouette over time (full / PCA), PCA variance, alive counts
``mass.png``               PCA scatter at the chosen times + silhouette over time
=========================  ===============================================================

``reuse=True`` loads a saved latent set instead of collecting again when its recorded
collection settings equal the requested ones.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from copskin.io.files import atomic_write_text

from .clusters import pca, plot_clusters, silhouette_over_time
from .collect import COLLECT_SEED_OFFSET, CollectConfig, collect_latents
from .latents import LatentSet
from .probe import DEFAULT_ALPHAS, fit_probe, plot_probe, probe_scores

__all__ = ["ProbeAnalysis", "MassAnalysis", "run_probe", "run_mass", "probe_markdown", "PAPER_PROBE"]

#: the paper's Table (linear probing of the GRU latent): RMSE (m, m/s) and r²
PAPER_PROBE = {"ball_x": {"rmse": 0.013, "r2": 0.76}, "ball_y": {"rmse": 0.019, "r2": 0.62},
               "ball_vx": {"rmse": 0.059, "r2": 0.23}, "ball_vy": {"rmse": 0.065, "r2": 0.15}}
_HEAD = {"ball_x": "x pos", "ball_y": "y pos", "ball_vx": "x vel", "ball_vy": "y vel"}


def _save_yaml(obj, path: Path) -> None:
    import yaml

    d = asdict(obj)
    atomic_write_text(path, yaml.safe_dump(json.loads(json.dumps(d)), sort_keys=False))


def _prepare(run_dir, cfg, out, name: str) -> tuple[Path, Path]:
    """Validate ``cfg``, make the output folder (default ``RUN/analysis``), save ``<name>.yaml``
    there; returns ``(run_dir, out)``."""
    cfg.validate()
    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / "analysis"
    out.mkdir(parents=True, exist_ok=True)
    _save_yaml(cfg, out / f"{name}.yaml")
    return run_dir, out


def _finite(x):
    """JSON-safe: NaN/Inf → None (recursively)."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def _write_json(path: Path, obj) -> None:
    atomic_write_text(path, json.dumps(_finite(obj), indent=1, allow_nan=False))


def _collect(run_dir, path: Path, cc: CollectConfig, reuse: bool, console, what: str) -> LatentSet:
    if reuse and path.exists():
        ds = LatentSet.load(path)
        if ds.meta.get("collect") == json.loads(json.dumps(cc.to_dict())):
            if console is not None:
                console.print(f"  reusing {path}")
            return ds
    ds = collect_latents(run_dir, cc, console=console if console is not None else False, description=what)
    ds.save(path)
    return ds


@dataclass
class ProbeAnalysis:
    """Linear-probe settings (defaults: the paper's 1000 train / 100 test trajectories of 5 s)."""

    train: int = 1000
    test: int = 100
    seconds: float = 5.0
    batch: int = 100
    checkpoint: str | None = None
    critic: bool = False
    folds: int = 5
    alphas: tuple[float, ...] = DEFAULT_ALPHAS
    rollout: int | None = None
    reuse: bool = False

    def validate(self) -> None:
        if int(self.train) < 2 or int(self.test) < 1:
            raise ValueError(f"ProbeAnalysis train/test: expected >= 2 / >= 1 trajectories, got {self.train}/{self.test}")
        if int(self.folds) < 2:
            raise ValueError(f"ProbeAnalysis folds: expected >= 2, got {self.folds}")
        if self.rollout is not None and not 0 <= int(self.rollout) < int(self.test):
            raise ValueError(f"ProbeAnalysis rollout: expected a test trajectory index in [0, {self.test}), got {self.rollout}")


def _check_alive(ds: LatentSet, what: str, need: int) -> None:
    n = int(ds.alive.sum())
    if n < need:
        raise ValueError(f"{what}: only {n} alive steps were collected (need >= {need}); collect more trajectories")


def _probe_block(train: LatentSet, test: LatentSet, cfg: ProbeAnalysis, critic: bool = False):
    if critic:
        train = LatentSet(train.critic_latents, train.states, train.state_names, train.dt, train.alive)
        test = LatentSet(test.critic_latents, test.states, test.state_names, test.dt, test.alive)
    probe = fit_probe(train, alphas=tuple(cfg.alphas), folds=min(int(cfg.folds), train.num_trajectories))
    return probe, probe_scores(probe, test)


def run_probe(run_dir, cfg: ProbeAnalysis | None = None, out=None, console=None) -> dict:
    """The linear-probe analysis of run ``run_dir`` (module docstring); returns the JSON dict."""
    cfg = cfg or ProbeAnalysis()
    run_dir, out = _prepare(run_dir, cfg, out, "probe")
    common = dict(seconds=cfg.seconds, batch=cfg.batch, critic=cfg.critic, checkpoint=cfg.checkpoint)
    train = _collect(run_dir, out / "latents_train.npz",
                     CollectConfig(cfg.train, seed_offset=COLLECT_SEED_OFFSET, **common), cfg.reuse, console, "train")
    test = _collect(run_dir, out / "latents_test.npz",
                    CollectConfig(cfg.test, seed_offset=COLLECT_SEED_OFFSET + 1, **common), cfg.reuse, console, "test")
    _check_alive(train, "train", 2)
    _check_alive(test, "test", 2)
    probe, scores = _probe_block(train, test, cfg)
    idx = int(cfg.rollout) if cfg.rollout is not None else int(np.argmax(test.steps))
    plot_probe(probe, test, out / "probe.png", index=idx)
    res = {"run": str(run_dir), "checkpoint": train.meta.get("checkpoint"), "latent": train.meta.get("latent"),
           "latent_dim": int(train.latents.shape[-1]), "state_frame": train.meta.get("state_frame"),
           "alpha": probe.alpha, "cv_r2": {f"{a:g}": v for a, v in probe.cv_r2.items()}, "scores": scores,
           "train": _summary(train), "test": _summary(test), "plotted_rollout": idx,
           "paper": PAPER_PROBE, "config": json.loads(json.dumps(asdict(cfg)))}
    if cfg.critic and train.critic_latents is not None:
        cprobe, cscores = _probe_block(train, test, cfg, critic=True)
        res["critic"] = {"alpha": cprobe.alpha, "scores": cscores, "latent_dim": int(train.critic_latents.shape[-1])}
    _write_json(out / "probe.json", res)
    atomic_write_text(out / "probe.md", probe_markdown([res]))
    res["files"] = {k: str(out / k) for k in ("probe.json", "probe.md", "probe.png", "latents_train.npz",
                                              "latents_test.npz", "probe.yaml")}
    return res


def _summary(ds: LatentSet) -> dict:
    fell = ds.variables.get("fell")
    return {"trajectories": ds.num_trajectories, "alive_steps": int(ds.alive.sum()),
            "mean_alive_s": float(ds.steps.mean() * ds.dt), "steps_per_trajectory": int(ds.latents.shape[1]),
            "fell": None if fell is None else float(fell.mean())}


def probe_markdown(results: list[dict]) -> str:
    """The paper-style probe table: one RMSE and one r² row per result (run), then the paper's."""
    names = list(results[0]["scores"])
    lines = ["**Linear probing of the policy latent: ball state on held-out trajectories**", "",
             "| run | | " + " | ".join(_HEAD.get(n, n) for n in names) + " |", "|---" * (len(names) + 2) + "|"]
    for r in results:
        label = Path(r["run"]).name + ("" if r.get("latent") == "rnn_hidden" else f" ({r.get('latent')})")
        lines.append(f"| {label} | RMSE | " + " | ".join(f"{r['scores'][n]['rmse']:.3f}" for n in names) + " |")
        lines.append(f"| | r² | " + " | ".join(f"{r['scores'][n]['r2']:.2f}" for n in names) + " |")
        if "critic" in r:
            lines.append("| (critic) | r² | " + " | ".join(f"{r['critic']['scores'][n]['r2']:.2f}" for n in names) + " |")
    if all(n in PAPER_PROBE for n in names):
        lines.append("| paper | RMSE | " + " | ".join(f"{PAPER_PROBE[n]['rmse']:.3f}" for n in names) + " |")
        lines.append("| | r² | " + " | ".join(f"{PAPER_PROBE[n]['r2']:.2f}" for n in names) + " |")
    r0 = results[0]
    lines += ["", f"RMSE in m (position) and m/s (velocity); states in the plate frame, relative to its centre. "
                  f"Train {r0['train']['trajectories']} / test {r0['test']['trajectories']} trajectories of "
                  f"{r0['config']['seconds']:g} s (alive steps only: {r0['train']['alive_steps']} / "
                  f"{r0['test']['alive_steps']}); ridge α by {r0['config']['folds']}-fold CV over trajectories."]
    return "\n".join(lines) + "\n"


@dataclass
class MassAnalysis:
    """Mass-cluster settings (defaults: the paper's 50/150/250 g, 100 trajectories of 5 s each)."""

    masses: tuple[float, ...] = (0.05, 0.15, 0.25)
    trajectories: int = 100
    seconds: float = 5.0
    batch: int = 100
    times: tuple[float, ...] = (0.5, 1.5, 3.0, 4.5)
    checkpoint: str | None = None
    reuse: bool = False
    overrides: dict = field(default_factory=dict)
    min_alive: int = 5

    def validate(self) -> None:
        if len(self.masses) < 2 or any(not m > 0 for m in self.masses) or len(set(self.masses)) != len(self.masses):
            raise ValueError(f"MassAnalysis masses: expected >= 2 distinct positive masses (kg), got {self.masses}")
        if int(self.trajectories) < 2:
            raise ValueError(f"MassAnalysis trajectories: expected >= 2 per mass, got {self.trajectories}")
        if int(self.min_alive) < 2:
            raise ValueError(f"MassAnalysis min_alive: expected >= 2 alive trajectories per mass, got {self.min_alive}")
        if not self.times or any(not t >= 0 for t in self.times):
            raise ValueError(f"MassAnalysis times: expected non-negative times (s), got {self.times}")


def run_mass(run_dir, cfg: MassAnalysis | None = None, out=None, console=None) -> dict:
    """The mass-cluster analysis of run ``run_dir`` (module docstring); returns the JSON dict."""
    cfg = cfg or MassAnalysis()
    run_dir, out = _prepare(run_dir, cfg, out, "mass")
    path = out / "latents_mass.npz"
    ccs = [CollectConfig(cfg.trajectories, cfg.seconds, cfg.batch, COLLECT_SEED_OFFSET + 100 + k,
                         {**cfg.overrides, "ball_mass": (float(m), float(m))}, checkpoint=cfg.checkpoint)
           for k, m in enumerate(cfg.masses)]
    want = json.loads(json.dumps([c.to_dict() for c in ccs]))
    ds = LatentSet.load(path) if cfg.reuse and path.exists() else None
    if ds is not None and ds.meta.get("collects") == want:
        if console is not None:
            console.print(f"  reusing {path}")
    else:
        sets = []
        for m, cc in zip(cfg.masses, ccs):
            part = collect_latents(run_dir, cc, console=console if console is not None else False,
                                   description=f"mass {m * 1000:g} g")
            got = part.variables.get("ball_mass")
            if got is None or not np.allclose(got, m, rtol=1e-9, atol=0):
                raise RuntimeError(f"mass {m}: the simulated ball masses are "
                                   f"{None if got is None else np.unique(got)}, not the requested one")
            part.labels = np.full(part.num_trajectories, float(m))
            sets.append(part)
        ds = LatentSet.concatenate(sets)
        ds.meta.pop("collect", None)
        ds.meta.update(collects=want, masses=[float(m) for m in cfg.masses])
        ds.save(path)
    if not ds.alive.any():
        raise ValueError("mass: no alive steps were collected")
    sil = silhouette_over_time(ds, int(cfg.min_alive), require_all=True)
    mean, comp, ratio = pca(ds.latents[ds.alive], 2)
    proj = LatentSet((ds.latents - mean) @ comp.T, ds.states, ds.state_names, ds.dt, ds.alive, ds.labels)
    sil_pca = silhouette_over_time(proj, int(cfg.min_alive), require_all=True)
    last = (ds.latents.shape[1] - 1) * ds.dt
    times = [t for t in cfg.times if t <= last + 1e-9] or [0.0, last / 2, last]
    plot_clusters(ds, out / "mass.png", times_s=tuple(times), silhouette_pca=sil_pca, sil=sil)
    alive_by_mass = {f"{m:g}": ds.alive[ds.labels == m].sum(0).tolist() for m in cfg.masses}
    at = {f"{t:g}": float(sil[min(int(round(t / ds.dt)), len(sil) - 1)]) for t in times}
    res = {"run": str(run_dir), "checkpoint": ds.meta.get("checkpoint"), "latent": ds.meta.get("latent"),
           "latent_dim": int(ds.latents.shape[-1]), "masses_kg": [float(m) for m in cfg.masses],
           "dt": ds.dt, "time_s": (np.arange(len(sil)) * ds.dt).tolist(),
           "silhouette": sil.tolist(), "silhouette_pca2": sil_pca.tolist(), "silhouette_at": at,
           "silhouette_mean": float(np.nanmean(sil)) if np.isfinite(sil).any() else None,
           "pca_explained_ratio": ratio.tolist(), "alive_by_mass": alive_by_mass,
           "fell_by_mass": {f"{m:g}": float(ds.variables["fell"][ds.labels == m].mean()) for m in cfg.masses},
           "config": json.loads(json.dumps(asdict(cfg)))}
    _write_json(out / "mass.json", res)
    res["files"] = {k: str(out / k) for k in ("mass.json", "mass.png", "latents_mass.npz", "mass.yaml")}
    return res
