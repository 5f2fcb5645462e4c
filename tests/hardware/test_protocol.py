"""XELA protocol: exact round trips of both formats, the stream map, and malformed frames.

Malformed frames come from hypothesis: one fault applied to a valid frame, with the reason
the parser must report; arbitrary text and bytes must never raise anything but FrameError."""

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from copskin.hardware.protocol import (REJECT_REASONS, FrameError, Layout, encode_modules, encode_whole,
                                       parse_frame, welcome_frame)
from copskin.tactile import xela

LAYOUT = Layout.allegro_right()
T = LAYOUT.num_taxels
MAX = 60_000


def counts_for(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 65536, (T, 3)).astype(np.uint16)


def test_layout_matches_the_explicit_stream_map(layout):
    assert layout.num_taxels == 368 and layout.names == xela.module_names()
    stream = np.arange(368 * 3).reshape(368, 3)
    by_module = xela.stream_to_modules(stream)
    mod_order = stream[layout.stream_perm]
    for name in layout.names:
        np.testing.assert_array_equal(mod_order[layout.slice(name)], by_module[name])
    # the default per-module keys are the XELA ids as integers
    assert layout.sensor_keys["13"] == "index_tip" and layout.sensor_keys["1"] == "thumb_middle"
    assert layout.sensor_keys["53"] == "palm_3" and len(layout.sensor_keys) == 18


@pytest.mark.parametrize("fmt", ["whole", "module"])
def test_round_trip_exact(fmt):
    c = counts_for(1)
    cal = np.random.default_rng(2).normal(size=(T, 3))
    enc = encode_whole if fmt == "whole" else encode_modules
    raw = parse_frame(enc(41, 1.7e9 + 0.25, c, LAYOUT, cal), LAYOUT)
    assert raw.format == fmt and raw.seq == 41 and raw.time == 1.7e9 + 0.25
    np.testing.assert_array_equal(raw.counts, c)
    np.testing.assert_array_equal(raw.calibrated, cal)  # JSON floats round-trip exactly
    assert raw.valid.all()


def test_whole_frame_is_stream_ordered_with_raw_newlines():
    c = counts_for(3)
    text = encode_whole(5, 1.0, c, LAYOUT)
    with pytest.raises(json.JSONDecodeError):
        json.loads(text)  # raw newlines inside 'data': not strict JSON, as real servers send
    obj = json.loads(text, strict=False)
    sensor = obj["1"]
    assert sensor["taxels"] == 368 and len(sensor["integer"]) == 1104 and "\n" in sensor["data"]
    for key in ("type", "version", "sendtime"):
        assert key in obj
    stream = np.array(sensor["integer"]).reshape(368, 3)
    order = xela.stream_order()
    for s in (0, 1, 100, 367):  # stream position s holds taxel k of module name
        name, k = order[s]
        np.testing.assert_array_equal(stream[s], c[LAYOUT.slice(name)][k])
    # without 'integer' the hex 'data' alone decodes identically
    del sensor["integer"]
    raw = parse_frame(json.dumps(obj), LAYOUT)
    np.testing.assert_array_equal(raw.counts, c)


def test_welcome_and_extra_keys():
    assert parse_frame(welcome_frame(), LAYOUT) is None
    obj = json.loads(encode_modules(3, 2.0, counts_for(4), LAYOUT))
    obj["extra"] = {"anything": [1, 2]}
    obj["13"]["vendor_field"] = "ok"
    assert parse_frame(json.dumps(obj), LAYOUT).seq == 3


# --- malformed frames --------------------------------------------------------------------
@st.composite
def malformed(draw):
    """``(message, reason)``: a valid frame with exactly one fault."""
    fmt = draw(st.sampled_from(["whole", "module"]))
    c = counts_for(draw(st.integers(0, 3)))
    text = (encode_whole if fmt == "whole" else encode_modules)(draw(st.integers(0, 10**6)), 1.5e9, c, LAYOUT)
    obj = json.loads(text, strict=False)
    key = "1" if fmt == "whole" else draw(st.sampled_from(sorted(LAYOUT.sensor_keys)))
    sensor = obj[key]
    fault = draw(st.sampled_from(["bad_hex", "bad_length", "missing_key", "not_json", "oversized",
                                  "non_finite", "bad_type", "out_of_range", "not_object", "unknown_sensor",
                                  "missing_sensor", "sensor_count"]))
    if fault == "bad_hex":
        sensor.pop("integer", None)
        toks = sensor["data"].replace("\n", "").split(",")
        bad = draw(st.one_of(st.from_regex(r"[0-9A-F]{5,7}", fullmatch=True),
                             st.text("GHIJKLMNOPQRSTUVWXYZgxz-+.#", min_size=1, max_size=5)))
        toks[draw(st.integers(0, len(toks) - 1))] = bad
        sensor["data"] = ",".join(toks)
    elif fault == "bad_length":
        field = "integer" if "integer" in sensor else "data"
        vals = sensor[field] if field == "integer" else sensor[field].replace("\n", "").split(",")
        k = draw(st.integers(1, 5))
        vals = vals[:-k] if draw(st.booleans()) else vals + vals[:k]
        sensor[field] = vals if field == "integer" else ",".join(vals)
    elif fault == "missing_key":
        where = draw(st.sampled_from(["message", "time", "taxels", "counts"]))
        if where in ("message", "time"):
            del obj[where]
        elif where == "taxels":
            del sensor["taxels"]
        else:
            sensor.pop("integer", None), sensor.pop("data", None)
    elif fault == "not_json":
        full = json.dumps(obj)
        return full[:draw(st.integers(1, len(full) - 1))], fault
    elif fault == "oversized":
        obj["pad"] = "x" * draw(st.integers(MAX, MAX + 5000))
    elif fault == "non_finite":
        if draw(st.booleans()):
            obj["time"] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        else:
            cal = [0.0] * (3 * sensor["taxels"])
            cal[draw(st.integers(0, len(cal) - 1))] = draw(st.sampled_from([math.nan, math.inf]))
            sensor["calibrated"] = cal
    elif fault == "bad_type":
        what = draw(st.sampled_from(["message", "time", "sensor", "integer"]))
        if what == "message":
            obj["message"] = draw(st.sampled_from([1.5, "12", [3], None, True]))
        elif what == "time":
            obj["time"] = draw(st.sampled_from(["now", None, [1.0], False]))
        elif what == "sensor":
            obj[key] = draw(st.sampled_from(["x", 3, [1, 2], None]))
        else:
            sensor["integer"] = list(c.reshape(-1)[:3 * sensor["taxels"]].tolist())
            sensor["integer"][draw(st.integers(0, 3 * sensor["taxels"] - 1))] = draw(st.sampled_from(["7F", 1.5, None]))
    elif fault == "out_of_range":
        sensor["integer"] = [32768] * (3 * sensor["taxels"])
        sensor["integer"][draw(st.integers(0, 3 * sensor["taxels"] - 1))] = draw(
            st.one_of(st.integers(65536, 10**9), st.integers(-10**9, -1)))
    elif fault == "not_object":
        return json.dumps(draw(st.sampled_from([[obj["message"]], 3, "frame", None, [[]]]))), fault
    elif fault == "unknown_sensor":
        obj[str(draw(st.integers(60, 999)))] = dict(sensor)
        obj["sensors"] = obj["sensors"] + 1
    elif fault == "missing_sensor":
        if fmt == "whole":  # a whole frame must say 368 taxels; drop one: wrong count
            sensor["taxels"] = 367
            return json.dumps(obj), "bad_length"
        del obj[key]
        obj["sensors"] -= 1
    elif fault == "sensor_count":
        obj["sensors"] = obj["sensors"] + draw(st.integers(1, 3))
    return json.dumps(obj), fault


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(malformed())
def test_malformed_frames_rejected_with_their_reason(case):
    message, reason = case
    with pytest.raises(FrameError) as info:
        parse_frame(message, LAYOUT, max_bytes=MAX)
    assert info.value.reason == reason, str(info.value)


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.text(max_size=300), st.binary(max_size=300),
                 st.recursive(st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=5),
                              lambda ch: st.lists(ch, max_size=4) | st.dictionaries(st.text(max_size=3), ch, max_size=4),
                              max_leaves=20).map(json.dumps)))
def test_arbitrary_input_never_crashes(message):
    try:
        out = parse_frame(message, LAYOUT)
    except FrameError as e:
        assert e.reason in REJECT_REASONS
    else:
        assert out is None or out.counts.shape == (T, 3)


def test_reject_reasons_cover_binary():
    with pytest.raises(FrameError) as info:
        parse_frame(b"\xff\xfe\x00", LAYOUT)
    assert info.value.reason == "not_text"
    with pytest.raises(FrameError) as info:
        parse_frame(None, LAYOUT)
    assert info.value.reason == "not_text"


# --- the same faults over loopback -------------------------------------------------------
@pytest.fixture
def live(servers, clients):
    """One emulator streaming valid whole-hand frames and one client, shared by all examples."""
    from copskin.hardware.sources import ResponseSource, StaticForces, TaxelResponse

    skin = TaxelResponse.randomized(seed=5, noise=0.0)
    emu = servers(ResponseSource(StaticForces(), skin), rate=100.0)
    cl = clients(emu.url, calibration=skin.truth, tare_on_connect=False, max_frame_bytes=MAX)
    assert cl.wait_for(lambda s: s.accepted >= 2, 5.0)
    return emu, cl


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(batch=st.lists(malformed(), min_size=1, max_size=4))
def test_malformed_over_loopback_counted_by_reason(live, batch):
    """Injected between valid frames, every malformed frame is rejected and counted under its
    reason; the connection survives and valid frames keep being accepted."""
    emu, cl = live
    before = cl.stats()
    emu.inject(*(m for m, _ in batch))
    n = len(batch)
    assert cl.wait_for(lambda s: s.total_rejected >= before.total_rejected + n, 5.0)
    assert cl.wait_for(lambda s: s.accepted >= before.accepted + 2, 5.0)
    after = cl.stats()
    want = {r: 0 for r in REJECT_REASONS}
    for _, r in batch:
        want[r] += 1
    got = {r: after.rejected[r] - before.rejected[r] for r in REJECT_REASONS}
    assert got == want
    assert after.connected and after.connections == 1 and after.regressions == 0 and after.internal_errors == 0


def test_subset_server_marks_only_its_modules_valid():
    tips = {"13": "index_tip", "23": "middle_tip", "33": "ring_tip", "3": "thumb_tip"}
    sub = Layout.allegro_right(sensor_keys=tips)
    c = counts_for(9)
    raw = parse_frame(encode_modules(1, 1.0, c, sub), sub)
    want = np.zeros(T, bool)
    for n in tips.values():
        want[sub.slice(n)] = True
    np.testing.assert_array_equal(raw.valid, want)
    np.testing.assert_array_equal(raw.counts[want], c[want])
    assert np.all(raw.counts[~want] == 0)
    with pytest.raises(ValueError, match="sensor_keys"):
        Layout.allegro_right(sensor_keys={"13": "pinky_tip"})
