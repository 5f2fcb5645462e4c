"""Paired comparison of two evaluations run on the same trial seeds (the simulator's and the
emulated world's, issue 18): is a difference more than the trials' chance?

Trial ``j`` of a condition has the same seed (peg yaw, ball, randomization) in both
evaluations, so the outcomes pair up. The **exact sign test** counts the discordant pairs,
``n_b = #{j: b_j > a_j}`` and ``n_a = #{j: a_j > b_j}`` (ties dropped), and under "no difference"
``n_b ~ Binomial(n_a + n_b, 1/2)``:

    p = min(1, 2 · P(X ≤ min(n_a, n_b))),  X ~ Binomial(n_a + n_b, 1/2)

(two-sided). On success flags this is the exact McNemar test; on times-to-fall it asks whether
one evaluation keeps the ball longer on more trials than chance allows. It uses only the
direction of each pair's difference, so one long trial cannot carry it.
"""

from __future__ import annotations

import math

from .protocol import group_label

__all__ = ["sign_test", "paired_rows"]


def sign_test(a, b) -> dict:
    """``a``, ``b``: equal-length sequences of numbers or bools, paired by index. Returns
    ``{"pairs", "a_better", "b_better", "p"}`` (``p`` = 1.0 without discordant pairs)."""
    a, b = list(a), list(b)
    if len(a) != len(b):
        raise ValueError(f"sign_test: expected paired sequences of equal length, got {len(a)} and {len(b)}")
    for name, seq in (("a", a), ("b", b)):
        for j, x in enumerate(seq):
            if isinstance(x, bool):
                continue
            if not isinstance(x, (int, float)) or math.isnan(x):
                raise ValueError(f"sign_test {name}[{j}]: expected a number or a bool, got {x!r}")
    na = sum(1 for x, y in zip(a, b) if float(x) > float(y))
    nb = sum(1 for x, y in zip(a, b) if float(y) > float(x))
    n, k = na + nb, min(na, nb)
    p = min(1.0, 2.0 * sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n) if n else 1.0
    return {"pairs": len(a), "a_better": na, "b_better": nb, "p": p}


def paired_rows(kind: str, a: dict[str, dict[str, list]], b: dict[str, dict[str, list]],
                groups: dict[str, str]) -> list[dict]:
    """The sign test of ``b`` against ``a`` per condition and per group (``overall`` rows, the
    conditions of a group pooled), in the row order of :func:`copskin.rl.protocol.summarize`.
    ``kind``: ``"success"`` compares the ``success`` flags, ``"time_to_fall"`` the ``time_s``.
    ``a``, ``b``: per condition the per-trial records; the conditions of ``b`` must be in ``a``
    with at least as many trials (``a`` is cut to ``b``'s count: the first trials are paired)."""
    key = {"success": "success", "time_to_fall": "time_s"}.get(kind)
    if key is None:
        raise ValueError(f"paired_rows kind: expected 'success' or 'time_to_fall', got {kind!r}")
    pairs = {}
    for c, rec in b.items():
        if c not in a:
            raise ValueError(f"paired_rows: condition {c!r} of b has no trials in a")
        yb = list(rec[key])
        ya = list(a[c][key])
        if len(ya) < len(yb):
            raise ValueError(f"paired_rows: condition {c!r} has {len(ya)} trials in a, fewer than b's {len(yb)}")
        pairs[c] = (ya[:len(yb)], yb)
    rows = [{"condition": c, "group": groups[c], **sign_test(*pairs[c])} for c in pairs]
    for g in dict.fromkeys(groups[c] for c in pairs):
        names = [c for c in pairs if groups[c] == g]
        rows.append({"condition": group_label(g), "group": g,
                     **sign_test([x for c in names for x in pairs[c][0]], [y for c in names for y in pairs[c][1]])})
    return rows
