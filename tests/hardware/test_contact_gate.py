"""The hardware contact gate (issue 17, defect 9): no phantom contact from idle noise with the
paper's estimator, no lost true contact, measured on idle noise and scripted presses."""

import numpy as np
import pytest
import torch

from copskin.hardware.contact_gate import ContactGate
from copskin.tactile.cop import CoPModel
from copskin.tactile.xela import allegro_right

torch.set_num_threads(1)
ARRAYS = allegro_right()
TIPS = ("index_tip", "middle_tip", "ring_tip", "thumb_tip")


def far_apart(array):
    d = np.linalg.norm(array.positions_np[:, None] - array.positions_np[None], axis=-1)
    i, j = np.unravel_index(np.argmax(d), d.shape)
    return int(i), int(j)


def test_two_far_apart_noise_taxels_give_no_contact():
    """The paper's estimator turns two far-apart taxels just above ε into a phantom contact of
    tenths of a newton; through the gate the module reads no contact."""
    tip = ARRAYS["index_tip"]
    i, j = far_apart(tip)
    f = np.zeros((30, 3))
    f[i] = 0.03 * tip.normals_np[i]
    f[j] = -0.03 * tip.normals_np[j]  # noise has any direction
    model = CoPModel(tip, method="paper", learnable=False)
    raw = model.taxels_to_cop(torch.as_tensor(f))
    assert bool(raw.active) and float(raw.force.norm()) > 0.1  # the phantom (0.6 N seen on idle data)
    gate = ContactGate([tip])
    (g,) = gate([f])
    assert not gate.state[0] and np.all(g == 0)
    assert not bool(model.taxels_to_cop(torch.as_tensor(g)).active)


def test_connected_set_keeps_the_press_and_drops_the_far_noise():
    tip = ARRAYS["middle_tip"]
    model = CoPModel(tip, method="paper", learnable=False)
    point = torch.tensor(tip.positions_np[12])
    press = model.cop_to_taxels(0.8 * torch.tensor(tip.normals_np[12]), point).detach().numpy()
    press[np.linalg.norm(press, axis=-1) < 0.025] = 0.0  # only the patch under the press
    noisy = press.copy()
    far = int(np.argmax(np.linalg.norm(tip.positions_np - tip.positions_np[12], axis=-1)))
    noisy[far] = [0.0, 0.04, 0.0]  # a noise spike on the far side
    gate = ContactGate([tip])
    (g,) = gate([noisy])
    assert gate.state[0] and np.all(g[far] == 0)
    np.testing.assert_array_equal(g, press)
    clean = model.taxels_to_cop(torch.as_tensor(press))
    gated = model.taxels_to_cop(torch.as_tensor(g))
    spiked = model.taxels_to_cop(torch.as_tensor(noisy))
    assert float((gated.point - clean.point).norm()) == 0.0
    assert float((spiked.point - clean.point).norm()) > 1e-4  # the spike pulls the raw point away


def test_hysteresis_turns_on_at_on_and_off_below_off():
    tip = ARRAYS["index_tip"]
    gate = ContactGate([tip], on=0.06, off=0.03)
    f = np.zeros((30, 3))
    seq = [0.05, 0.07, 0.04, 0.031, 0.029, 0.05]
    states = []
    for load in seq:
        f[12] = [0, 0, load]
        gate([f])
        states.append(bool(gate.state[0]))
    assert states == [False, True, True, True, False, False]
    with pytest.raises(ValueError, match="off"):
        ContactGate([tip], on=0.03, off=0.06)
    with pytest.raises(ValueError, match="module_forces"):
        gate([f, f])


def test_idle_noise_false_contacts_vanish_and_presses_are_kept():
    """5 mN per-axis noise (the emulator's default skin) on the four fingertips: the paper's
    estimator reports false contacts, the gate none; scripted presses (0–1.5 N, ≥ 0.1 N
    counted) are never lost."""
    from copskin.hardware.sources import ScriptedPresses

    rng = np.random.default_rng(0)
    models = [CoPModel(ARRAYS[m], method="paper", learnable=False) for m in TIPS]
    gate = ContactGate([ARRAYS[m] for m in TIPS])
    sigma, frames = 0.005, 3000
    # the same draws as frame by frame, tip by tip; the stateless estimator runs on all frames at once
    noise = rng.normal(0, sigma, (frames, len(TIPS), 30, 3))
    raw_on = sum(int(m.taxels_to_cop(torch.as_tensor(noise[:, i])).active.sum()) for i, m in enumerate(models))
    gated_on = 0
    for frame in noise:
        gated_on += int(gate(list(frame)) and gate.state.sum())
    assert raw_on >= 3 and gated_on == 0, (raw_on, gated_on)
    src = ScriptedPresses(modules=TIPS, peak=1.5, rate=100.0)
    gate.reset()
    lost = checked = 0
    for k in range(0, 400, 2):
        true = [src.press(m, k)[0].norm().item() for m in TIPS]
        forces = src.forces(k, 0.0)
        noisy = [forces[src.layout.slice(m)] + rng.normal(0, sigma, (30, 3)) for m in TIPS]
        gate(noisy)
        for i, f_true in enumerate(true):
            if f_true >= 0.1:
                checked += 1
                lost += int(not gate.state[i])
    assert checked > 200 and lost == 0


def test_thresholds_scale_with_the_measured_noise():
    """At 10 mN per-axis noise the fixed thresholds (set for 5 mN) let noise through; scaled
    for the measured noise (ContactGate.for_noise) they do not, and presses are kept."""
    from copskin.hardware.sources import ScriptedPresses

    g = ContactGate.for_noise([ARRAYS["index_tip"]], 0.01)
    assert (g.eps, g.on, g.off) == pytest.approx((0.05, 0.12, 0.06))
    d = ContactGate.for_noise([ARRAYS["index_tip"]], 0.005)
    assert (d.eps, d.on, d.off) == pytest.approx((0.025, 0.06, 0.03))
    rng = np.random.default_rng(1)
    fixed = ContactGate([ARRAYS[m] for m in TIPS])
    scaled = ContactGate.for_noise([ARRAYS[m] for m in TIPS], 0.01)
    on_fixed = on_scaled = 0
    for _ in range(500):
        noise = [rng.normal(0, 0.01, (30, 3)) for _ in TIPS]
        fixed(noise)
        scaled(noise)
        on_fixed += int(fixed.state.sum())
        on_scaled += int(scaled.state.sum())
    assert on_fixed > 50 and on_scaled == 0, (on_fixed, on_scaled)
    src = ScriptedPresses(modules=TIPS, peak=1.5, rate=100.0)
    scaled.reset()
    lost = 0
    for k in range(0, 400, 2):
        forces = src.forces(k, 0.0)
        scaled([forces[src.layout.slice(m)] + rng.normal(0, 0.01, (30, 3)) for m in TIPS])
        lost += sum(int(not scaled.state[i]) for i, m in enumerate(TIPS) if src.press(m, k)[0].norm() >= 0.15)
    assert lost == 0


def test_tare_window_measures_the_noise():
    from copskin.hardware.protocol import Layout
    from copskin.hardware.tare import TareWindow

    lay = Layout.allegro_right()
    rng = np.random.default_rng(2)
    w = TareWindow(lay, 400, max_spread=None)
    for _ in range(400):
        w.add(33000 + rng.normal(0, 4.0, (368, 3)), np.ones(368, bool))
    assert np.median(w.noise) == pytest.approx(4.0, rel=0.03)
    offset, temp_ref = w.result(np.zeros((368, 3)))
    assert np.abs(offset - 33000).max() < 6 * 4.0 / 20 and temp_ref is None
