"""The table ``copskin hw check`` prints (rich): one summary block and one row per module
(the statistics it shows are :mod:`copskin.hardware.check`'s).

Noise in mN is ``σ_counts / 700 · 1000`` at the nominal gain (700 counts/N): an indication
until gains are measured.
"""

from __future__ import annotations

import numpy as np

__all__ = ["print_report", "print_press", "sequence_summary"]

NOMINAL_COUNTS_PER_N = 700.0


def sequence_summary(steps: dict, stats) -> str:
    """How ``message`` behaved: ``steps`` {difference: count} over the idle window."""
    n = sum(steps.values())
    if not n:
        return "one frame"
    parts = []
    if steps.get(1):
        parts.append(f"+1 on {steps[1]}/{n} frames")
    if steps.get(0):
        parts.append(f"repeated on {steps[0]}/{n} (accepted while the server time advances)")
    gaps = sum(v for k, v in steps.items() if k > 1)
    if gaps:
        parts.append(f"gaps on {gaps}/{n}")
    if stats.regressions:
        parts.append(f"{stats.regressions} dropped")
    return ", ".join(parts)


def print_report(console, url: str, first, idle, stats, layout, rest_spread: float = 150.0) -> list[str]:
    """Print the idle report; returns the problems found (empty: all good). A taxel whose
    counts spread more than ``rest_spread`` over the window means the hand was not idle."""
    from rich.table import Table

    problems = []
    keys = {"whole": "one whole-hand sensor", "id": "sensors keyed by module id",
            "position": "sensors keyed by position (1, 2, ...)"}.get(first.keys, first.keys)
    models = ", ".join(sorted(set(first.models))) or "?"
    console.print(f"[bold]XELA server {url}[/bold]")
    console.print(f"  rate        {idle.rate_hz:.1f} Hz over {idle.frames} frames")
    console.print(f"  sequence    {sequence_summary(idle.seq_steps, stats)}")
    console.print(f"  format      {first.format} ({keys}); model {models}")
    console.print(f"  hand        {first.hand or 'not stated by the server'} (layout: {layout.hand})")
    if first.calibrated is not None:
        console.print("  calibrated  the server's own calibration is ON (copskin uses the counts unless "
                      "server.use_calibrated)")
    if idle.temp is not None:
        console.print(f"  temperature {idle.temp.min():.2f}-{idle.temp.max():.2f} K (mean {idle.temp.mean():.2f})")
    else:
        console.print("  temperature not sent")
    if stats.total_rejected:
        worst = max(stats.rejected, key=stats.rejected.get)
        problems.append(f"{stats.total_rejected} frames rejected")
        console.print(f"  [red]rejected    {stats.total_rejected} ({worst}: {stats.reject_examples.get(worst, '')})[/red]")
    table = Table(title="idle level and noise per module (counts; noise in mN at 700 counts/N)")
    mapping = {"id": layout.sensor_keys, "position": layout.position_keys or {}}.get(first.keys, {})
    key_of = {n: k for k, n in mapping.items()}
    for col in ("module", "key", "taxels", "mean x", "mean y", "mean z", "noise median", "noise max", "dead", "stuck"):
        table.add_column(col, justify="left" if col == "module" else "right")
    for name in layout.names:
        sl = layout.slice(name)
        m, sd = idle.mean[sl], idle.std[sl].max(axis=1)
        dead, stuck = int(idle.dead[sl].sum()), int(idle.stuck[sl].sum())
        med = float(np.median(sd))
        mx = float(sd.max())
        style = "red" if dead or stuck else ""
        table.add_row(name, key_of.get(name, "-"), str(sl.stop - sl.start), f"{m[:, 0].mean():.0f}", f"{m[:, 1].mean():.0f}",
                      f"{m[:, 2].mean():.0f}", f"{med:.1f} ({med / NOMINAL_COUNTS_PER_N * 1e3:.1f})",
                      f"{mx:.1f} ({mx / NOMINAL_COUNTS_PER_N * 1e3:.1f})", str(dead), str(stuck), style=style)
    console.print(table)
    if idle.spread is not None:
        moving = (idle.spread.max(axis=1) > rest_spread) & ~idle.dead
        if moving.any():
            from copskin.hardware.tare import describe_row

            worst = int(np.argmax(np.where(moving, idle.spread.max(axis=1), 0)))
            problems.append(f"not idle: {int(moving.sum())} taxels moved more than {rest_spread:g} counts "
                            f"(most: {describe_row(layout, worst)}, {idle.spread[worst].max():.0f}); the "
                            "offsets written are not a rest level — check again untouched")
            console.print(f"[red]{problems[-1]}[/red]")
    if idle.dead.any() or idle.stuck.any():
        problems.append(f"{int(idle.dead.sum())} dead and {int(idle.stuck.sum())} stuck taxels")
    return problems


def print_press(console, press, expected: str | None = None) -> list[str]:
    """Print the sign test's result; returns the problems found (``expected``: the module the
    person was asked to press)."""
    if press is None:
        console.print("[red]sign test: no press seen; z sign left nominal[/red]")
        return ["no press seen: the sign is not measured"]
    srv = "" if press.server_sign_z is None else f"; server calibrated z sign {press.server_sign_z:+d}"
    console.print(f"sign test: {press.module} pressed, z counts {press.dz:+.0f} → library z sign "
                  f"{press.sign_z:+d}{srv}")
    if expected is not None and press.module != expected:
        console.print(f"[red]the press on {expected} arrived as {press.module}: the stream map or the "
                      f"server's wiring (server.sensor_keys) is wrong[/red]")
        return [f"pressed {expected}, the stream says {press.module}"]
    return []
