"""copskin: the Center-of-Pressure tactile representation for sim-to-real manipulation.

Layers (imports go downward only): ``tactile`` (geometry, CoP model, encodings; torch and
numpy only) → ``robot`` / ``sim`` (MuJoCo) → tasks, calibration, sysid → rl → analysis,
hardware → ``cli``.
"""

__version__ = "0.1.0"
