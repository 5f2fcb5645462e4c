"""The real-hardware path: XELA server protocol, client, emulator and the HDF5 recorder.

Raw sensor counts live only in this package; everything it hands out is SI (newtons,
metres, seconds) in the tactile core's module and taxel order. The network and file
dependencies (``websockets``, ``h5py``; the ``hw`` extra) are imported by the modules that
need them, so ``import copskin.hardware`` stays light:

* :mod:`.protocol` — parse, validate and encode XELA frames (no network);
* :mod:`.calibration` — counts → newtons (offset/tare, gain, sign) and taxel rotations;
* :mod:`.xela` — the asynchronous WebSocket client with a synchronous ``latest()``;
* :mod:`.sources` and :mod:`.emulator` — a WebSocket server speaking the same protocol;
* :mod:`.recorder` — append-only, crash-safe HDF5 recordings and their reader;
* :mod:`.hand` — the hand interface (extension point for real drivers) and the safety layer;
* :mod:`.sim` — one MuJoCo simulation serving the XELA stream (``SimForces``) and the
  emulated hand (``SimHand``).

Later: ``deploy.py`` (the policy loop), which needs the tasks' observation and action pipeline.
"""
