"""Calibration without a force sensor: taxel orientations from joint torques (paper Sec. 3.3),
the recording format it reads, simulated data collection, sim–real mapping alignment and
sensor-delay estimation. Heavy dependencies (h5py, mujoco) load inside the functions that use them."""
