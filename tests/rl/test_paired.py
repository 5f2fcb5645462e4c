"""The paired sign test of two evaluations on the same seeds (copskin.rl.paired)."""

import math

import pytest

from copskin.hardware.world_eval import world_tables
from copskin.rl.paired import paired_rows, sign_test
from copskin.rl.protocol import summarize


def test_sign_test_exact_binomial_values():
    # 12 pairs better in b, 3 in a: p = 2 * P(X <= 3), X ~ Bin(15, 1/2) = 2 * 576 / 32768
    a = [False] * 12 + [True] * 3 + [True] * 40
    b = [True] * 12 + [False] * 3 + [True] * 40
    t = sign_test(a, b)
    assert (t["pairs"], t["a_better"], t["b_better"]) == (55, 3, 12)
    assert t["p"] == pytest.approx(2 * (1 + 15 + 105 + 455) / 2 ** 15)
    assert sign_test(b, a)["p"] == t["p"]  # two-sided: symmetric
    # one discordant pair: p = 1; all 10 one way: p = 2 / 1024
    assert sign_test([1.0, 2.0], [1.0, 3.0])["p"] == 1.0
    assert sign_test([0.0] * 10, [1.0] * 10)["p"] == pytest.approx(2 / 1024)
    assert sign_test([], [])["p"] == 1.0
    # balanced discordance is chance: 5 / 5 gives p = 1 (capped)
    assert sign_test([1] * 5 + [0] * 5, [0] * 5 + [1] * 5)["p"] == 1.0


def test_sign_test_uses_the_direction_only():
    a = [1.0, 1.0, 1.0, 1.0]
    assert sign_test(a, [20.0, 0.9, 0.9, 0.9])["p"] == sign_test(a, [1.1, 0.9, 0.9, 0.9])["p"]


def test_sign_test_bad_input_names_it():
    with pytest.raises(ValueError, match="equal length, got 2 and 3"):
        sign_test([1, 2], [1, 2, 3])
    with pytest.raises(ValueError, match=r"sign_test b\[1\]: expected a number"):
        sign_test([1.0, 2.0], [1.0, math.nan])
    with pytest.raises(ValueError, match="kind"):
        paired_rows("reward", {}, {}, {})


def _rec(success):
    return {"success": list(success), "time_s": [1.0] * len(success), "terminated": [True] * len(success),
            "diverged": [False] * len(success), "completion_s": [0.5] * len(success)}


def test_paired_rows_follow_summarize_and_pool_groups():
    sim = {"circle": _rec([True, False, False, True]), "ood/circle": _rec([False, False, True, True])}
    world = {"circle": _rec([True, True, True]), "ood/circle": _rec([False, False, False])}
    groups = {"circle": "nominal", "ood/circle": "ood"}
    rows = paired_rows("success", sim, world, groups)
    assert [r["condition"] for r in rows] == [r["condition"] for r in summarize("success", world, groups)]
    by = {r["condition"]: r for r in rows}
    assert (by["circle"]["b_better"], by["circle"]["a_better"], by["circle"]["pairs"]) == (2, 0, 3)
    assert (by["ood overall"]["b_better"], by["ood overall"]["a_better"]) == (0, 1)
    with pytest.raises(ValueError, match="'square' of b has no trials in a"):
        paired_rows("success", sim, {"square": _rec([True])}, {"square": "nominal"})
    with pytest.raises(ValueError, match="fewer than b's 5"):
        paired_rows("success", sim, {"circle": _rec([True] * 5)}, groups)


def _result(test):
    rows = summarize("success", {"circle": _rec([True] * 3)}, {"circle": "nominal"})
    sim = {"rows": rows, "paired_rows": rows}
    if test:
        sim["paired_test"] = paired_rows("success", {"circle": _rec([False] * 3)}, {"circle": _rec([True] * 3)},
                                         {"circle": "nominal"})
    return {"task": "insertion", "label": "cop", "rows": rows, "sim": sim, "world_name": "real",
            "calibration": "truth", "trials_per_condition": 3, "sim_trials_per_condition": 10, "eval_cap_s": 30.0}


def test_world_table_shows_the_paired_test_and_dashes_for_old_results():
    new = world_tables([_result(True)]).splitlines()
    assert new[0].endswith("| world better / worse, p |")
    assert new[2].endswith("| 3 / 0, 0.25 |")  # 3 discordant pairs all one way: 2 / 8
    old = world_tables([_result(False)]).splitlines()
    assert old[2].endswith("| – |")
