"""``copskin eval POLICY_DIR --world emulator``: the paper's protocol through the deployment stack.

For every condition the world runs (:meth:`~.world_tasks.WorldTask.conditions` of the task's
protocol, :func:`copskin.rl.protocol.protocol_for`: balancing, one condition per evaluation
ball; insertion, the nominal, OOD-init and 40 % masked groups, one condition per shape (the
round trip is left out: in the world every observation goes through the taxels); each with the evaluation cap
``eval_cap_s``) the task is built exactly as the simulator's evaluation builds it —
``sim_trials`` environments (the shipped ``eval/results.json``'s ``trials_per_condition``, else
10), seeded ``seed + 10_000 + condition index`` — so environment ``j`` holds the same ball or
peg, masses, frictions, tilts, offsets and Table 7 actuator draw as the simulator's trial ``j``.
The first ``trials`` of them then run, one by one, in an :class:`~.world.EmulatedWorld` made
from that environment's model and state (:func:`~.world_tasks.task_world`), under the gap of a
``real.yaml`` (:class:`~.world_config.WorldConfig`), and reached only through the deployment
stack:

1. the world's XELA server (a real WebSocket server, raw counts, whole-hand format) and a
   :class:`~.xela.XelaClient` with the skin calibration (``truth``: the emulated skin's true
   calibration file, what a perfect bring-up writes; ``nominal``: none, nominal gains, signs
   and rotations; or a calibration YAML, e.g. from ``copskin hw check`` / ``calibrate fit``);
2. the deploy start-up: a tare at rest over ``tare_seconds`` of idle frames (the skin
   untouched, before the plate or the peg is placed), the contact gate's thresholds from the
   tare noise, the watchdog's ``max_age = max(0.1, 2.5 / rate)``;
3. the deploy loop (:func:`~.deploy.run_loop`, lock-step in the world's simulated time): the
   exported ONNX policy, its sidecar's observation, the training action pipeline (the
   sidecar's action scale and EMA, checked against the task's), the
   :class:`~.hand.SafetyLayer`, the :class:`~.world.WorldHand`, starting from the targets the
   servos hold (the trial's initial targets).

Metric (identical to the simulator's): the task's referee (:mod:`.world_tasks`) applies the
task's own termination tests to the world's simulation at every control boundary ``k · dt``
(``k ≥ 1``); the first boundary at which it says the trial is over ends it, a trial it never
ends runs to the cap (``ceil(eval_cap_s / dt)`` ticks). Balancing: time-to-fall (the ball's
centre more than its radius below the plate's default top; the cap if it never falls).
Insertion: success (goal reached while ≥ 2 fingertip pads hold the peg) and its completion
time; failure (dropped, tilted, released) ends the trial. The referee reads the simulation;
the policy never sees it.

Output (``--out``; by default balancing's ``<policy>/eval/world_<name>.{json,md}`` next to the
shipped ``results.json``, insertion's ``eval_out/insertion/<obs>/``, never the committed
results): the world config, the calibration used, per-trial outcomes and deploy counters, the
summary rows (:func:`~copskin.rl.protocol.summarize`), and the simulator's rows from the
shipped ``results.json`` — over all its trials and over the same (paired) trial indices — with
the ratio emulator / simulator per condition (time-to-fall; insertion: success rate).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import torch

from copskin.io.files import atomic_write_text
from copskin.rl.config import RunConfig
from copskin.rl.paired import paired_rows
from copskin.rl.protocol import EVAL_SEED_OFFSET, protocol_for, summarize
from copskin.rl.runner import base_env, make_env
from copskin.sim.contact import SimCoP
from copskin.tactile.cop import CoPResult
from copskin.tactile.representations import encode

from .bringup import derive_max_age
from .calibration import XelaCalibration
from .deploy import gate_noise as idle_noise, run_loop
from .hand import SafetyConfig, SafetyLayer
from .policy import ObservationBuilder, Policy, deploy_estimator, load_sidecar
from .world import WorldHand, WorldSkin
from .world_config import WorldConfig, default_world_path
from .world_tasks import WorldTask, task_world, taxel_mask_of, world_task
from .xela import XelaClient

__all__ = ["evaluate_in_world", "run_world_trial", "world_tables", "OracleBuilder", "CALIBRATIONS", "OBSERVATIONS"]

CALIBRATIONS = ("truth", "nominal")
#: ``deploy``: the hardware observation (taxels → CoP); ``oracle``: the simulator's own contact
#: observation of the world's true state (a diagnostic that bypasses the skin)
OBSERVATIONS = ("deploy", "oracle")


def _oracle_class():
    class OracleBuilder(ObservationBuilder):
        """The deploy observation with its contact part replaced by the training simulator's
        contact observation of the world's current true state (:class:`~copskin.sim.contact.SimCoP`,
        normal-only as in training; ``taxel``: its ``cop_to_taxels``), no noise, no delay.
        Joint angles and the previous action still come through the deploy path. A diagnostic:
        it separates the skin → CoP gap from the rest of the world's gap."""

        def __init__(self, sidecar, world):
            super().__init__(sidecar, contact_gate=False)

            self.world = world
            self.reader = SimCoP(world.model, modules=self.modules, normal_only=self.normal_only)

        def contact(self, module_forces):
            c = self.reader.from_data(self.world.data)
            if self.rep == "base":
                return np.zeros(0)
            if self.rep == "taxel":
                return encode("taxel", taxel_forces=list(self.reader.taxels(c).values())).numpy()
            res = CoPResult(force=torch.from_numpy(c.force), point=torch.from_numpy(c.point),
                            normal=torch.zeros(len(self.modules), 3, dtype=torch.float64),
                            active=torch.from_numpy(c.active))
            return encode(self.rep, res).numpy()

    return OracleBuilder


def __getattr__(name):
    if name == "OracleBuilder":
        return _oracle_class()
    raise AttributeError(name)


def _calibration(which, world: WorldConfig):
    if isinstance(which, XelaCalibration):
        return which, "file"
    if which == "truth":
        return WorldSkin.true_calibration(world), "truth"
    if which == "nominal":
        return XelaCalibration.nominal_for(), "nominal"
    return XelaCalibration.load(which), str(which)


def run_world_trial(world, side: dict, policy, calibration, steps: int, tare_seconds: float = 1.0,
                    contact_gate: bool = True, max_step: float = 0.05, cop_method: str | None = None,
                    observation: str = "deploy", cop_normal: str | None = None,
                    task: WorldTask | None = None, torque_caps=None, taxel_mask: float = 0.0,
                    mask_seed: int = 0) -> dict:
    """One trial in ``world`` (an :class:`~.world.EmulatedWorld` with a referee) for at most
    ``steps`` control ticks through the deploy path (module docstring, steps 1–3). Returns the
    task's record (:meth:`~.world_tasks.WorldTask.record`, default balancing's: ``time_s``,
    ``terminated``, ``time_out``, ``diverged``, ``steps``; insertion adds ``success``,
    ``completion_s``, ``failure``) and ``holds``, ``frames``, ``gate_noise_mN``, ``safety``,
    ``wall_s``. ``torque_caps`` ``(16,)`` N·m: the safety layer's PD torque caps (default
    :data:`~.hand.TORQUE_CAPS`, the hand's). ``taxel_mask``: the fraction of taxel readings the
    deploy observation drops each tick (:class:`~.policy.ObservationBuilder`, seeded ``mask_seed``;
    the protocol's ``masked`` condition)."""

    task = world_task("balance") if task is None else task
    if taxel_mask > 0 and observation == "oracle":
        raise ValueError("taxel_mask: the oracle observation reads no taxels; expected 0 with observation='oracle'")
    wall0 = time.perf_counter()
    act = side["action"]
    dt = float(side["control"]["dt_s"])
    client = world.connect(lambda url, clock: XelaClient(url, calibration=calibration, tare_on_connect=False,
                                                         clock=clock, recv_timeout=60.0, ping_interval=None))
    try:
        rate = world.cfg.stream.rate_hz
        frames = max(5, int(round(rate * tare_seconds)))
        fut = client.request_tare(frames)
        world.idle_frames(frames)
        fut.result(10.0)
        gate_noise = idle_noise(client, side["observation"]["modules"]) if contact_gate else None
        max_age = derive_max_age(rate)
        client.stale_after = max_age
        safety = SafetyLayer(SafetyConfig(lower=np.array(act["joint_lower_rad"]),
                                          upper=np.array(act["joint_upper_rad"]),
                                          max_step=max_step, kp=float(act.get("kp", 3.0)), max_age=max_age,
                                          **({} if torque_caps is None else {"torque_caps": np.asarray(torque_caps)})))
        hand = WorldHand(world)
        world.start()
        policy.reset()
        if observation == "oracle":
            builder = _oracle_class()(side, world)
        else:
            builder = ObservationBuilder(side, contact_gate=contact_gate, gate_noise=gate_noise, cop_method=cop_method,
                                         cop_normal=cop_normal, taxel_mask=taxel_mask, mask_seed=mask_seed)
        stats = run_loop(policy, side, client, hand, safety, steps, stop=world.check, max_holds=None,
                         clock=world.clock, sleep=world.sleep, initial_targets=hand.targets, builder=builder)
        # the loop judged every boundary before its last tick's; judge that one, then the end
        if not world.check():
            world.advance_to(stats.steps * dt)
            world.check()
    finally:
        client.stop()
        world.close()
    rec = task.record(world, steps, dt)
    rec.update({"holds": int(stats.holds), "frames": int(world.frames),
                "gate_noise_mN": None if gate_noise is None else 1e3 * gate_noise, "safety": dict(safety.counters),
                "wall_s": time.perf_counter() - wall0})
    return rec


def evaluate_in_world(policy_dir, world: WorldConfig | None = None, trials: int = 10, calibration="truth",
                      sim_trials: int | None = None, overrides: dict | None = None, console=None,
                      contact_gate: bool = True, tare_seconds: float = 1.0, write: bool = True, out=None,
                      policy=None, conditions=None, cop_method: str | None = None, observation: str = "deploy",
                      cop_normal: str | None = None, torque_caps=None) -> dict:
    """Evaluate a shipped/exported policy directory through the world (module docstring).

    Args:
        policy_dir: holds ``run.yaml``, ``policy.onnx`` and its ``policy.yaml``.
        world: the gap (default: the shipped ``real.yaml``).
        trials: trials per condition run in the world (the first ``trials`` environments).
        calibration: ``"truth"``, ``"nominal"``, a calibration YAML path or an
            :class:`~.calibration.XelaCalibration`.
        sim_trials: environments per condition batch (default: the shipped simulator
            evaluation's ``trials_per_condition``, else 10), so trial ``j`` is the simulator's ``j``.
        overrides: task config overrides for every condition (as ``copskin eval --set``).
        policy: an object with ``act(obs)`` and ``reset()`` instead of the ONNX policy (tests).
        conditions: condition names to run (default all the world runs for the task:
            balancing's balls, insertion's shapes).
        cop_method: the deploy observation's taxels → CoP estimator (``"refined"`` or
            ``"paper"``; ``None``: deploy's default for the policy, :func:`~.policy.deploy_estimator`).
        observation: ``"deploy"`` (the hardware observation) or ``"oracle"`` (:class:`OracleBuilder`).
        cop_normal: ``"surface"`` or ``"estimate"`` (``None``: as ``cop_method``).
        torque_caps: ``(16,)`` N·m, the safety layer's PD torque caps instead of the hand's
            (a diagnostic: the simulator's actuators saturate at the same caps but keep the
            target, while the safety layer moves the target to ``q ± cap / kp``).
    """
    if observation not in OBSERVATIONS:
        raise ValueError(f"observation: expected one of {OBSERVATIONS}, got {observation!r}")
    if cop_method not in ("paper", "refined", None):
        raise ValueError(f"cop_method: expected 'paper' or 'refined', got {cop_method!r}")
    policy_dir = Path(policy_dir)
    world = WorldConfig.load(_default_path()) if world is None else world
    world.validate()
    cfg = RunConfig.load(policy_dir / "run.yaml")
    try:
        wt = world_task(cfg.task)
    except ValueError as exc:
        raise ValueError(f"policy_dir {policy_dir}: {exc}") from None
    onnx = policy_dir / "policy.onnx"
    side = load_sidecar(onnx)
    cop_method, cop_normal = deploy_estimator(side, cop_method, cop_normal)
    pol = Policy(onnx) if policy is None else policy
    sim_path = policy_dir / "eval" / "results.json"
    sim = json.loads(sim_path.read_text()) if sim_path.is_file() else None
    if sim_trials is None:
        sim_trials = int(sim["trials_per_condition"]) if sim else 10
    if not (isinstance(trials, int) and 1 <= trials <= sim_trials):
        raise ValueError(f"trials: expected an integer in [1, {sim_trials}] (the simulator's batch), got {trials!r}")
    cal, cal_name = _calibration(calibration, world)
    overrides = dict(overrides or {})
    proto = protocol_for(cfg.task, trials=sim_trials, task_overrides={**cfg.task_overrides, **overrides})
    proto.validate()
    runs = {c.name for c in wt.conditions(proto, observation)}
    names = [c.name for c in proto.conditions if c.name in runs]
    if conditions is not None:
        bad = [c for c in conditions if c not in names]
        if bad:
            raise ValueError(f"conditions: unknown {bad}; expected names from {names}")
    dt = float(side["control"]["dt_s"])
    act = side["action"]
    per, groups, details = {}, {}, {}
    # the index in the protocol's full list sets the seed, as in the simulator's evaluation
    for i, cond in enumerate(proto.conditions):
        if cond.name not in runs or (conditions is not None and cond.name not in conditions):
            continue
        env = make_env(cfg, seed_offset=EVAL_SEED_OFFSET + i, num_envs=sim_trials, **{**overrides, **cond.overrides})
        task = base_env(env)
        steps = int(task.max_episode_length)
        if abs(task.control_dt - dt) > 1e-9:
            raise ValueError(f"policy_dir {policy_dir}: sidecar control period {dt} s != the task's "
                             f"{task.control_dt} s")
        for key, mine in (("scale_rad", task.cfg.action.scale), ("ema_alpha", task.cfg.action.alpha)):
            if abs(float(act[key]) - float(mine)) > 1e-12:
                raise ValueError(f"policy_dir {policy_dir}: sidecar action.{key} {act[key]} != the task's {mine}")
        recs = []
        for j in range(trials):
            w = task_world(task, j, world, side["observation"]["modules"], trial=1000 * i + j,
                           referee=lambda m, j=j: wt.referee(task, j, m))
            recs.append(run_world_trial(w, side, pol, cal, steps, tare_seconds=tare_seconds, contact_gate=contact_gate,
                                        cop_method=cop_method, observation=observation, cop_normal=cop_normal,
                                        task=wt, torque_caps=torque_caps,
                                        taxel_mask=taxel_mask_of({**overrides, **cond.overrides}),
                                        mask_seed=1000 * i + j))
            if console is not None:
                r = recs[-1]
                console.print(f"  world {world.name} {policy_dir.name} {cond.name} trial {j}: {wt.describe(r)} "
                              f"({r['holds']} holds, {r['frames']} frames, {r['wall_s']:.1f} s wall)")
        per[cond.name] = {k: [r[k] for r in recs] for k in wt.keys}
        details[cond.name] = [{k: r[k] for k in ("holds", "frames", "gate_noise_mN", "safety", "wall_s", "failure")
                               if k in r} for r in recs]
        groups[cond.name] = cond.group
    rows = summarize(proto.kind, per, groups)
    res = {"policy": str(policy_dir), "task": wt.name, "label": sim["label"] if sim else cfg.obs, "kind": proto.kind,
           "world": world.to_dict(), "world_name": world.name, "calibration": cal_name,
           "trials_per_condition": trials, "sim_trials_per_condition": sim_trials, "eval_cap_s": proto.eval_cap_s,
           "task_overrides": overrides, "contact_gate": contact_gate, "cop_method": cop_method,
           "cop_normal": cop_normal, "observation": observation, "trials": per, "groups": groups,
           "details": details, "rows": rows, "sim": _sim_rows(sim, per, groups, summarize) if sim else None}
    if write:
        _write(Path(out) if out else Path(wt.default_out(policy_dir)), res)
    return res


def _default_path():
    return default_world_path()


def _sim_rows(sim: dict, per: dict, groups: dict, summarize) -> dict:
    """The simulator's rows (shipped results): over all its trials of the conditions run here,
    and over the same trial indices (paired)."""
    all_t = {c: sim["trials"][c] for c in per if c in sim["trials"]}
    paired = {c: {k: v[:len(per[c]["time_s"])] for k, v in rec.items()} for c, rec in all_t.items()}
    g = {c: groups[c] for c in all_t}
    return {"source": "eval/results.json", "trials_per_condition": sim.get("trials_per_condition"),
            "rows": summarize(sim["kind"], all_t, g), "paired_rows": summarize(sim["kind"], paired, g),
            "paired_test": paired_rows(sim["kind"], paired, {c: per[c] for c in paired}, g)}


def world_tables(results: list[dict]) -> str:
    """Markdown: per representation and condition, simulator (all trials, and the paired
    trials), emulator world, the ratio emulator / simulator (paired) of the task's headline
    number (balancing: time-to-fall; insertion: success rate) and the paired sign test
    (:mod:`copskin.rl.paired`: trials the world did better / worse on, p). Results of one task."""
    tasks = {r.get("task", "balance") for r in results}
    if len(tasks) != 1:
        raise ValueError(f"world_tables results: expected one task, got {sorted(tasks)}")
    wt = world_task(tasks.pop())
    lines = ["| Representation | condition | simulator (all) | simulator (paired) | emulator world | ratio "
             "| world better / worse, p |",
             "|---|---|---|---|---|---|---|"]
    for r in results:
        sim = {row["condition"]: row for row in (r["sim"] or {}).get("rows", [])}
        paired = {row["condition"]: row for row in (r["sim"] or {}).get("paired_rows", [])}
        tests = {row["condition"]: row for row in (r["sim"] or {}).get("paired_test", [])}
        for row in r["rows"]:
            c = row["condition"]
            s_all, s_p, t = sim.get(c), paired.get(c), tests.get(c)
            ratio = wt.score(row) / wt.score(s_p) if s_p and wt.score(s_p) > 0 else math.nan
            test = f"{t['b_better']} / {t['a_better']}, {t['p']:.2g}" if t else "–"
            lines.append(f"| {r['label']} | {c} | {wt.cell(s_all)} | {wt.cell(s_p)} | {wt.cell(row)} | "
                         f"{'–' if math.isnan(ratio) else f'{ratio:.2f}'} | {test} |")
    r0 = results[0]
    what = ("Time-to-fall (s), mean ± std over trials" if wt.name == "balance" else
            "Success rate, completion time (s) of the successful trials (mean ± std); ratio: success rates")
    lines += ["", f"{what}. World {r0['world_name']!r}, calibration "
                  f"{r0['calibration']!r}, observation {r0.get('observation', 'deploy')!r} (CoP "
                  f"{r0.get('cop_method', 'paper')!r}, normal {r0.get('cop_normal', 'estimate')!r}), "
                  f"{r0['trials_per_condition']} emulator trials per condition (the first of the simulator's "
                  f"{r0['sim_trials_per_condition']}, same seeds); cap {r0['eval_cap_s']:g} s. Last column: "
                  f"the paired trials on which the world did better / worse than the simulator, and the exact "
                  f"two-sided sign test's p (McNemar on success flags)."]
    return "\n".join(lines) + "\n"


def _write(out_dir: Path, res: dict) -> dict:
    stem = f"world_{res['world_name']}" + ("" if res["calibration"] == "truth" else f"_{Path(res['calibration']).stem}")
    stem += "" if res.get("cop_method", "paper") == "paper" else f"_{res['cop_method']}"
    stem += "" if res.get("cop_normal", "estimate") == "estimate" else f"_{res['cop_normal']}"
    stem += "" if res.get("observation", "deploy") == "deploy" else f"_{res['observation']}"
    paths = {"json": out_dir / f"{stem}.json", "md": out_dir / f"{stem}.md"}
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(paths["json"], json.dumps(res, indent=1))
    atomic_write_text(paths["md"], world_tables([res]))
    res["written"] = {k: str(v) for k, v in paths.items()}
    return paths
