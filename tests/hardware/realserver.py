"""A loopback test server whose frames have the shapes of recorded real XELA server messages.

Independent of copskin's encoder (``protocol.encode_*``), so that a parser bug mirrored in our
own encoder cannot hide. Shapes (reference/hardware.md, "what real servers do"):

* whole hand: ``{"message", "time", "type": "routine", "version": "<string>", "sendtime",
  "sensors": 1, "1": {"data": hex with raw newlines, "integer": [1104], "sensor": "1",
  "taxels": 368, "model": "XR23AHRCPP" | "XR23AHLCPP", "time", "temp": [368 K],
  "ups": [368 floats]}}`` — no ``calibrated`` unless the server's calibration is on;
* per module: sensors keyed ``"1"``, ``"2"``, … by position (not by module id), hex ``data``,
  ``"calibrated": null``.

Idle counts like a real idle hand: z near 36 600, x and y spread per taxel, a few counts of
noise. Scenario controls: :meth:`press` (add z counts on a module), :meth:`stall` /
:meth:`resume` (stop sending with the socket open), :meth:`close_clients` (close mid-stream),
``seq="constant"`` (the vendor simulator's ``message`` that never increments), ``rate``.
"""

from __future__ import annotations

import asyncio
import json
import threading
import time

import numpy as np

from copskin.hardware.layout import default_position_order
from copskin.tactile import xela

MODEL_NAMES = {"uSPa44": "XR1944", "uSPa46": "XR1946", "uSCuAH": "XR1922"}


class RealShapeServer:
    def __init__(self, fmt: str = "whole", rate: float = 100.0, hand: str = "right", seq: str = "increment",
                 calibrated_sign=None, gain: float = 700.0, noise: float = 3.0, seed: int = 0,
                 position_order=None):
        assert fmt in ("whole", "module") and seq in ("increment", "constant")
        self.fmt, self.rate, self.hand, self.seq_mode = fmt, rate, hand, seq
        self.calibrated_sign = None if calibrated_sign is None else np.asarray(calibrated_sign, float)
        self.gain, self.noise = gain, noise
        self.rng = np.random.default_rng(seed)
        self.mods = xela.MODULES
        self.counts_of = {n: xela._TAXELS[m] for n, _, m in self.mods}
        self.offsets, off = {}, 0
        for n, _, _ in self.mods:
            self.offsets[n] = off
            off += self.counts_of[n]
        T = self.T = off
        self.idle = np.empty((T, 3))
        self.idle[:, :2] = 32768 + self.rng.uniform(-3000, 3000, (T, 2))
        self.idle[:, 2] = 36600 + self.rng.uniform(-400, 400, T)
        self.extra = np.zeros((T, 3))
        self.order = tuple(position_order or default_position_order())
        self.seq = 0
        self.sent = 0
        self._paused = False
        self._clients: set = set()
        self._loop = self._thread = self._server = None
        self.port = None

    # scenario controls --------------------------------------------------------------------
    def rows(self, module: str) -> slice:
        return slice(self.offsets[module], self.offsets[module] + self.counts_of[module])

    def press(self, module: str | None, z_counts: float = 2000.0) -> None:
        """Add ``z_counts`` on every taxel of ``module`` (None: release everything)."""
        self.extra[:] = 0
        if module is not None:
            self.extra[self.rows(module), 2] = z_counts

    def stall(self) -> None:
        self._paused = True

    def resume(self) -> None:
        self._paused = False

    def close_clients(self) -> None:
        for ws in list(self._clients):
            asyncio.run_coroutine_threadsafe(ws.close(), self._loop)

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    # frames ---------------------------------------------------------------------------------
    def counts(self) -> np.ndarray:
        c = self.idle + self.extra + self.rng.normal(0, self.noise, self.idle.shape)
        return np.clip(np.rint(c), 0, 65535).astype(np.int64)

    def _whole(self, t: float, c: np.ndarray) -> str:
        rows = [self.offsets[n] + k for n, k in xela.stream_order()]
        flat = c[rows].reshape(-1)
        hexs = [f"{v:04X}" for v in flat]
        data = ",\n".join(",".join(hexs[i:i + 24]) for i in range(0, len(hexs), 24))
        sensor = {"data": "@@", "integer": flat.tolist(), "sensor": "1", "taxels": len(rows),
                  "model": "XR23AHRCPP" if self.hand == "right" else "XR23AHLCPP", "time": t,
                  "temp": [305.0 + 0.01 * (i % 7) for i in range(len(rows))],
                  "ups": [0.0] * len(rows)}
        if self.calibrated_sign is not None:
            f = (c - np.rint(self.idle)) / self.gain * self.calibrated_sign * np.array([1, 1, -1])
            sensor["calibrated"] = f[rows].reshape(-1).tolist()
        body = {"message": self.seq, "time": t, "type": "routine", "version": "1.7.6_137302", "sendtime": t,
                "sensors": 1, "1": sensor}
        return json.dumps(body).replace('"@@"', json.dumps(data).replace("\\n", "\n"), 1)

    def _module(self, t: float, c: np.ndarray) -> str:
        body = {"message": self.seq, "time": t, "sensors": len(self.order)}
        model = {n: m for n, _, m in self.mods}
        for pos, name in enumerate(self.order, start=1):
            vals = c[self.rows(name)].reshape(-1)
            body[str(pos)] = {"data": ",".join(f"{v:04X}" for v in vals), "sensor": str(pos),
                              "taxels": self.counts_of[name], "model": MODEL_NAMES[model[name]], "calibrated": None,
                              "time": t}
        return json.dumps(body)

    def frame(self) -> str:
        t = time.time()
        c = self.counts()
        return self._whole(t, c) if self.fmt == "whole" else self._module(t, c)

    # server ---------------------------------------------------------------------------------
    async def _handler(self, ws):
        await ws.send(json.dumps({"message": "Welcome", "time": time.time(), "sensors": 0}))
        self._clients.add(ws)
        try:
            await ws.wait_closed()
        finally:
            self._clients.discard(ws)

    async def _produce(self):
        from websockets.asyncio.server import broadcast

        period = 1.0 / self.rate
        while True:
            if not self._paused and self._clients:
                broadcast(list(self._clients), self.frame())
                self.sent += 1
                self.seq += int(self.seq_mode == "increment")
            await asyncio.sleep(period)

    def start(self) -> "RealShapeServer":
        from websockets.asyncio.server import serve

        ready = threading.Event()

        def main():
            loop = asyncio.new_event_loop()
            self._loop = loop

            async def up():
                self._server = await serve(self._handler, "127.0.0.1", 0, compression=None, ping_interval=None)
                self.port = self._server.sockets[0].getsockname()[1]
                self._producer = asyncio.create_task(self._produce())
                ready.set()

            loop.run_until_complete(up())
            loop.run_forever()
            self._producer.cancel()
            self._server.close()
            loop.run_until_complete(self._server.wait_closed())
            loop.close()

        self._thread = threading.Thread(target=main, daemon=True)
        self._thread.start()
        ready.wait(5)
        return self

    def stop(self) -> None:
        if self._loop is not None:
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(5)
