"""The real-hardware path: XELA server protocol, client, emulator and the HDF5 recorder.

Raw sensor counts live only in this package; everything it hands out is SI (newtons,
metres, seconds) in the tactile core's module and taxel order. The network and file
dependencies (``websockets``, ``h5py``; the ``hw`` extra) are imported by the modules that
need them, so ``import copskin.hardware`` stays light:

* :mod:`.layout` — module order and how a server keys its sensors (by id or by position);
* :mod:`.protocol` — parse, validate and encode XELA frames (no network);
* :mod:`.calibration` — counts → newtons (offset/tare, gain, sign) and taxel rotations;
* :mod:`.xela` — the asynchronous WebSocket client with a synchronous ``latest()``
  (:mod:`.decoder` counts → newtons, :mod:`.tare` tare at rest, :mod:`.xela_stats` counters);
* :mod:`.bringup` and :mod:`.check` — start-up steps and ``copskin hw check``;
* :mod:`.sources` and :mod:`.emulator` — a WebSocket server speaking the same protocol;
* :mod:`.recorder` — append-only, crash-safe HDF5 recordings and their reader;
* :mod:`.hand` — the hand interface (extension point for real drivers) and the safety layer;
* :mod:`.sim` — one MuJoCo simulation serving the XELA stream (``SimForces``) and the
  emulated hand (``SimHand``);
* :mod:`.deploy` (with :mod:`.policy` and :mod:`.contact_gate`) — ``copskin deploy``.
"""
