"""Plausibility and identity of frames (issue 17: values bounded, the hand detected from the
model name, the two count encodings cross-checked), positional keys, and the calibration
file's server and temperature sections."""

import json

import numpy as np
import pytest

from copskin.hardware.calibration import XelaCalibration
from copskin.hardware.decoder import XelaDecoder
from copskin.hardware.layout import default_position_order
from copskin.hardware.protocol import (MAX_CALIBRATED_N, FrameError, Layout, encode_modules, encode_whole,
                                       parse_frame)

LAYOUT = Layout.allegro_right()
T = LAYOUT.num_taxels


def counts(seed=0):
    return np.random.default_rng(seed).integers(30000, 40000, (T, 3)).astype(np.uint16)


def reason(text):
    with pytest.raises(FrameError) as info:
        parse_frame(text, LAYOUT)
    return info.value.reason, str(info.value)


@pytest.mark.parametrize("fmt", ["whole", "module"])
def test_absurd_calibrated_values_are_out_of_range(fmt):
    cal = np.zeros((T, 3))
    cal[5, 2] = 1e300
    enc = encode_whole if fmt == "whole" else encode_modules
    r, msg = reason(enc(1, 1.0, counts(), LAYOUT, cal))
    assert r == "out_of_range" and "plausible" in msg
    cal[5, 2] = 0.99 * MAX_CALIBRATED_N  # large but finite and within the bound: accepted
    assert parse_frame(enc(1, 1.0, counts(), LAYOUT, cal), LAYOUT).calibrated[5, 2] == 0.99 * MAX_CALIBRATED_N


def test_integer_and_data_must_agree():
    obj = json.loads(encode_whole(1, 1.0, counts(), LAYOUT), strict=False)
    obj["1"]["integer"][7] = (obj["1"]["integer"][7] + 1) % 65536
    r, msg = reason(json.dumps(obj))
    assert r == "inconsistent" and "value 7" in msg
    del obj["1"]["data"]  # integer alone: accepted as given
    raw = parse_frame(json.dumps(obj), LAYOUT)
    assert not raw.both_encodings
    assert parse_frame(encode_whole(1, 1.0, counts(), LAYOUT), LAYOUT).both_encodings


def test_left_hand_is_detected_from_the_model_name():
    text = encode_whole(1, 1.0, counts(), LAYOUT, handedness="left")
    r, msg = reason(text)
    assert r == "wrong_hand" and "XR23AHLCPP" in msg
    obj = json.loads(encode_whole(1, 1.0, counts(), LAYOUT), strict=False)
    obj["1"]["handedness"] = "left"  # model says right
    assert reason(json.dumps(obj))[0] == "inconsistent"
    raw = parse_frame(encode_whole(1, 1.0, counts(), LAYOUT), LAYOUT)
    assert raw.hand == "right" and raw.models == ("XR23AHRCPP",)


def test_temperature_kept_only_when_plausible():
    obj = json.loads(encode_whole(1, 1.0, counts(), LAYOUT, temp_k=301.5), strict=False)
    raw = parse_frame(json.dumps(obj), LAYOUT)
    np.testing.assert_array_equal(raw.temp, np.full(T, 301.5))
    obj["1"]["temp"] = [28.0] * T  # Celsius, not kelvin: not trusted
    assert parse_frame(json.dumps(obj), LAYOUT).temp is None
    for bad in (["301"] * T, [True] * T, [None] * T, [301.0] * (T - 1), [[301.0]] * T):
        obj["1"]["temp"] = bad
        assert parse_frame(json.dumps(obj), LAYOUT).temp is None


def test_positional_keys_round_trip_and_mapping():
    assert LAYOUT.position_keys["1"] == "thumb_tip" and len(LAYOUT.position_keys) == 18
    assert tuple(LAYOUT.position_keys.values()) == default_position_order()
    c = counts(3)
    raw = parse_frame(encode_modules(4, 2.0, c, LAYOUT, keys="position"), LAYOUT)
    assert raw.keys == "position"
    np.testing.assert_array_equal(raw.counts, c)
    raw = parse_frame(encode_modules(4, 2.0, c, LAYOUT, keys="id"), LAYOUT)
    assert raw.keys == "id"
    np.testing.assert_array_equal(raw.counts, c)
    explicit = Layout.allegro_right(sensor_keys={"13": "index_tip"})
    assert explicit.position_keys is None
    with pytest.raises(ValueError, match="keys"):
        encode_modules(1, 1.0, c, explicit, keys="position")
    with pytest.raises(ValueError, match="position_order"):
        Layout.allegro_right(position_order=["index_tip", "index_tip"])


def test_emulator_speaks_positional_keys(servers, clients, skin):
    from copskin.hardware.sources import ResponseSource, StaticForces

    emu = servers(ResponseSource(StaticForces(), skin), format="module", keys="position")
    cl = clients(emu.url, calibration=skin.truth, tare_on_connect=False)
    assert cl.wait_for(lambda s: s.accepted >= 5, 5.0)
    assert cl.stats().total_rejected == 0
    np.testing.assert_allclose(cl.latest().forces, 0.0, atol=1e-3)


def test_calibration_file_server_and_temperature_sections(tmp_path):
    base = XelaCalibration.nominal_for()
    coeff = np.zeros((T, 3))
    coeff[LAYOUT.slice("index_tip"), 2] = 4.0  # counts per kelvin
    keys = {str(i + 1): n for i, n in enumerate(reversed(default_position_order()))}
    cal = XelaCalibration(Layout.allegro_right(sensor_keys=keys), base.offset, base.gain, base.sign, base.rotations,
                          False, coeff, 300.0, True, [1, 1, -1])
    cal.save(tmp_path / "skin.yaml")
    back = XelaCalibration.load(tmp_path / "skin.yaml")
    assert back.use_server and list(back.server_sign) == [1, 1, -1]
    assert back.layout.sensor_keys == keys and back.layout.position_keys is None
    np.testing.assert_array_equal(back.temp_coeff, coeff)
    np.testing.assert_array_equal(back.temp_ref, np.full(T, 300.0))
    # 2 K warmer: z counts drift by +8 on index_tip; the correction removes exactly that
    c = np.full((T, 3), 32768.0)
    c[LAYOUT.slice("index_tip"), 2] += 8.0
    f = back.counts_to_taxel_forces(c, temp=np.full(T, 302.0))
    np.testing.assert_allclose(f, 0.0, atol=1e-12)
    assert np.abs(back.counts_to_taxel_forces(c)).max() == pytest.approx(8.0 / 700.0)
    with pytest.raises(ValueError, match="server.use_calibrated"):
        XelaCalibration.from_dict({"format": "copskin.xela_calibration/1", "server": {"use_calibrated": "yes"}})
    with pytest.raises(ValueError, match="server_sign"):
        XelaCalibration(base.layout, base.offset, base.gain, base.sign, base.rotations, server_sign=[1, 0, 1])


def test_masked_taxels_read_as_absent(tmp_path):
    base = XelaCalibration.nominal_for()
    mask = np.zeros(T, bool)
    sl = LAYOUT.slice("ring_tip")
    mask[[sl.start + 3, sl.start + 17]] = True
    cal = XelaCalibration(base.layout, base.offset, base.gain, base.sign, base.rotations, masked=mask)
    cal.save(tmp_path / "m.yaml")
    back = XelaCalibration.load(tmp_path / "m.yaml")
    np.testing.assert_array_equal(back.masked, mask)
    assert back.to_dict()["modules"]["ring_tip"]["masked"] == [3, 17]
    c = np.full((T, 3), 32768, np.uint16)
    c[:, 2] = 33468  # 1 N everywhere
    f = XelaDecoder(back).decode(parse_frame(encode_whole(1, 1.0, c, LAYOUT), LAYOUT), 0.0)
    assert not f.valid[mask].any() and f.valid[~mask].all()
    assert np.all(f.forces_t[mask] == 0) and np.allclose(f.forces_t[~mask, 2], -1.0)
    with pytest.raises(ValueError, match="masked"):
        XelaCalibration.from_dict({"format": "copskin.xela_calibration/1", "modules": {"ring_tip": {"masked": [30]}}})


def test_decoder_never_mixes_sources():
    """Server calibration off: the counts, even when 'calibrated' is present. On: the server's
    values times the sign, and a frame without them is refused."""
    c = counts(5)
    cal = np.random.default_rng(1).normal(size=(T, 3))
    raw_cal = parse_frame(encode_whole(1, 1.0, c, LAYOUT, cal), LAYOUT)
    raw_plain = parse_frame(encode_whole(2, 1.1, c, LAYOUT), LAYOUT)
    off = XelaDecoder(XelaCalibration.nominal_for())
    assert off.decode(raw_cal, 0.0).source == "counts" and off.decode(raw_plain, 0.0).source == "counts"
    base = XelaCalibration.nominal_for()
    on = XelaDecoder(XelaCalibration(base.layout, base.offset, base.gain, base.sign, base.rotations,
                                     use_server=True, server_sign=[-1, 1, -1]))
    np.testing.assert_array_equal(on.decode(raw_cal, 0.0).forces_t, cal * [-1, 1, -1])
    with pytest.raises(FrameError) as info:
        on.decode(raw_plain, 0.0)
    assert info.value.reason == "no_calibrated"


def test_positional_subset_server_is_refused_with_the_fix_named_and_read_with_explicit_keys():
    c = counts(8)
    frame = json.loads(encode_modules(1, 1.0, c, LAYOUT, keys="position"))
    for k in range(5, 19):  # a server with only its first four positions
        del frame[str(k)]
    frame["sensors"] = 4
    r, msg = reason(json.dumps(frame))
    assert r == "missing_sensor" and "by position" in msg and "server.sensor_keys" in msg
    order = list(LAYOUT.position_keys.values())[:4]
    sub = Layout.allegro_right(sensor_keys={str(i + 1): n for i, n in enumerate(order)})
    raw = parse_frame(json.dumps(frame), sub)
    for n in order:
        np.testing.assert_array_equal(raw.counts[sub.slice(n)], c[sub.slice(n)])
    assert raw.valid.sum() == sum(sub.count(n) for n in order)


def test_hex_fast_path_agrees_with_the_general_parser():
    """4-digit tokens take a vectorised path; odd spacing, short tokens and bad tokens take the
    general one, with the same result or reason."""
    from copskin.hardware.protocol import _hex_counts

    vals = np.random.default_rng(4).integers(0, 65536, 90)
    four = ",\n".join(f"{v:04X}" for v in vals)
    short = ",".join(f"{v:X}" for v in vals)  # 1-4 digits
    lower = " , ".join(f"{v:04x}" for v in vals)
    for text in (four, short, lower):
        np.testing.assert_array_equal(_hex_counts(text, "1"), vals)
    assert len(_hex_counts("7E D9", "1")) == 2  # whitespace inside a token separates, as before
    for bad in ("7ED9,GHIJ", "7ED9,12345", "7ED9,+1F2"):
        with pytest.raises(FrameError) as info:
            _hex_counts(bad, "1")
        assert info.value.reason == "bad_hex"
