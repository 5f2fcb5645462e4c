import math

import numpy as np
import pytest
import torch


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


from copskin.calibration.synthetic import synthetic_recording  # noqa: F401,E402
