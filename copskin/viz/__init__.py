"""The web viewer: the hand in 3D, its taxels and CoP, live or from a recording (``copskin viz``).

Built on viser (the ``viz`` extra), imported only by :mod:`.server`; the rest is numpy:

* :mod:`.markers` — one frame of taxel forces → world-frame dots, colours, arrows, CoP arrows;
* :mod:`.kinematics` — the hand's drawn geoms and their poses from the MuJoCo model;
* :mod:`.touch` — the whole hand's CoP (``taxels_to_cop``) and markers for one frame;
* :mod:`.timeline` — the replay clock (slider row ↔ time, pause, speed) and the force traces;
* :mod:`.sources` — non-blocking frame sources: XELA client, simulation, recording, deploy tap;
* :mod:`.server` — the viser page and its update thread;
* :mod:`.browser` — headless Chromium over DevTools (the browser test, documentation images);
* ``copskin viz`` is :mod:`copskin.cli.viz`.
"""
