import math

import numpy as np
import pytest
import torch


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


from copskin.calibration.synthetic import synthetic_recording  # noqa: F401,E402


def _whole_hand(path, rec, rotations_used, module="index_middle"):
    """Write ``rec`` (one module, taxel frames) as the hardware recorder logs a session: all 16
    joints, 368 taxels in module order, sensor frames with ``rotations_used`` applied, counts
    through the nominal XELA calibration."""
    from copskin.hardware.calibration import XelaCalibration
    from copskin.hardware.protocol import Layout
    from copskin.hardware.recorder import Recorder, hardware_fields
    from copskin.robot.hand_data import JOINT_NAMES

    layout = Layout.allegro_right()
    cal = XelaCalibration.nominal_for(layout)
    sl = layout.slice(module)
    cols = [JOINT_NAMES.index(j) for j in rec.joint_names]
    f_s = np.einsum("nij,tnj->tni", rotations_used, rec.taxel_forces)
    with Recorder(path, hardware_fields(), flush_period=0.05) as w:
        for t in range(rec.num_frames):
            q = np.zeros(16)
            tau = np.full(16, 0.01)  # other joints: something the export must not take
            q[cols], tau[cols] = rec.q[t], rec.tau[t]
            taxels = np.zeros((368, 3))
            taxels[sl] = f_s[t]
            w.append(time=1.7e9 + rec.time[t], xela_seq=t, xela_time=rec.time[t],
                     counts=np.clip(np.round(cal.forces_to_counts(taxels)), 0, 65535), taxels=taxels,
                     cop_force=np.zeros((18, 3)), cop_point=np.zeros((18, 3)), cop_active=np.zeros(18, bool),
                     q=q, tau=tau, q_target=q, action=np.zeros(16))


@pytest.fixture
def whole_hand():
    """Writer of a whole-hand hardware recording from a one-module calibration recording."""
    return _whole_hand
