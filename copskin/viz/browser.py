"""Headless Chromium over the DevTools protocol: open the viewer's page, screenshot it.

For the viewer's browser test and for making documentation images; no browser automation
package, only ``websockets`` (already the ``hw`` extra's) and a Chromium binary (Debian's
``chromium`` package). :func:`find_chromium` says where one is (``COPSKIN_CHROMIUM``, else
``chromium``, ``chromium-browser``, ``google-chrome`` on ``PATH``) or ``None``.

:class:`HeadlessChromium` starts ``chromium --headless`` with WebGL on SwiftShader (software
rendering, no GPU or display needed) and a throw-away profile, opens one page and talks to it
over its DevTools WebSocket: :meth:`~HeadlessChromium.open` (navigate), :meth:`~HeadlessChromium.evaluate`
(JavaScript), :meth:`~HeadlessChromium.screenshot` (PNG bytes → ``(H, W, 3)`` uint8 with
:func:`png_to_array`). :func:`screenshot` saves a PNG of a page after a wait (``copskin viz
--screenshot``).
"""

from __future__ import annotations

import base64
import collections
import io
import json
import os
import re
import shutil
import subprocess
import tempfile
import threading
import time
import urllib.request

import numpy as np

from copskin.io.files import atomic_path

__all__ = ["find_chromium", "HeadlessChromium", "png_to_array", "BrowserError", "screenshot"]

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


class BrowserError(RuntimeError):
    """The browser could not be started or did not answer."""


def find_chromium() -> str | None:
    """Path of a Chromium binary, or ``None`` (``COPSKIN_CHROMIUM`` overrides the search)."""
    env = os.environ.get("COPSKIN_CHROMIUM")
    if env:
        return env if os.path.isfile(env) and os.access(env, os.X_OK) else None
    for name in CANDIDATES:
        p = shutil.which(name)
        if p:
            return p
    return None


def png_to_array(png: bytes) -> np.ndarray:
    """PNG bytes → ``(H, W, 3)`` uint8 RGB."""
    import matplotlib.image

    img = matplotlib.image.imread(io.BytesIO(png), format="png")
    if img.dtype != np.uint8:
        img = np.rint(np.asarray(img) * 255).astype(np.uint8)
    return img[..., :3]


class HeadlessChromium:
    """One headless Chromium with one page (module docstring).

    Args:
        size: window ``(width, height)`` in pixels.
        binary: the executable (default :func:`find_chromium`).
        timeout: seconds to wait for the browser to start and for each command.
    """

    def __init__(self, size=(1000, 700), binary: str | None = None, timeout: float = 60.0):
        self.binary = binary or find_chromium()
        if self.binary is None:
            raise BrowserError("no Chromium found (install Debian's 'chromium' or set COPSKIN_CHROMIUM)")
        self.timeout = float(timeout)
        self._profile = tempfile.mkdtemp(prefix="copskin-chromium-")
        args = [self.binary, "--headless", "--no-sandbox", "--no-first-run", "--disable-extensions",
                "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
                "--remote-debugging-port=0", f"--user-data-dir={self._profile}",
                f"--window-size={int(size[0])},{int(size[1])}", "about:blank"]
        self.proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self._ws = None
        self._id = 0
        self.events: list[str] = []
        try:
            port = self._devtools_port()
            self._ws = self._connect_page(port)
        except BaseException:
            self.close()
            raise

    def _devtools_port(self) -> int:
        """Read stderr in a daemon thread (so a chatty browser never blocks on a full pipe) until
        it names its DevTools port."""
        found = threading.Event()
        state = {"port": None, "lines": collections.deque(maxlen=20)}

        def drain():
            for line in self.proc.stderr:
                state["lines"].append(line.strip())
                m = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", line)
                if m and state["port"] is None:
                    state["port"] = int(m.group(1))
                    found.set()
            found.set()

        threading.Thread(target=drain, name="chromium-stderr", daemon=True).start()
        found.wait(self.timeout)
        if state["port"] is None:
            raise BrowserError(f"{self.binary} did not start its DevTools endpoint: "
                               f"{' | '.join(list(state['lines'])[-5:])}")
        return state["port"]

    def _connect_page(self, port: int):
        from websockets.sync.client import connect

        deadline = time.monotonic() + self.timeout
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as r:
                    pages = [p for p in json.load(r) if p.get("type") == "page"]
                if pages:
                    break
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise BrowserError("Chromium opened no page")
            time.sleep(0.1)
        return connect(pages[0]["webSocketDebuggerUrl"], max_size=64 * 1024 * 1024, open_timeout=self.timeout)

    def send(self, method: str, **params) -> dict:
        """One DevTools command; its ``result`` (events that arrive meanwhile are kept in
        :attr:`events`)."""
        self._id += 1
        mid = self._id
        self._ws.send(json.dumps({"id": mid, "method": method, "params": params}))
        deadline = time.monotonic() + self.timeout
        while True:
            msg = self._recv(deadline, method)
            if msg.get("id") == mid:
                if "error" in msg:
                    raise BrowserError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            if "method" in msg:
                self.events.append(msg["method"])

    def _recv(self, deadline: float, what: str) -> dict:
        left = deadline - time.monotonic()
        if left <= 0:
            raise BrowserError(f"no answer to {what} within {self.timeout:g} s")
        try:
            return json.loads(self._ws.recv(timeout=left))
        except TimeoutError:
            raise BrowserError(f"no answer to {what} within {self.timeout:g} s") from None

    def open(self, url: str) -> None:
        """Navigate to ``url`` and wait for its load event."""
        self.send("Page.enable")
        self.events.clear()
        self.send("Page.navigate", url=url)
        deadline = time.monotonic() + self.timeout
        while "Page.loadEventFired" not in self.events:
            msg = self._recv(deadline, f"the load of {url}")
            if "method" in msg:
                self.events.append(msg["method"])

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page."""
        r = self.send("Runtime.evaluate", expression=expression, returnByValue=True)
        return r.get("result", {}).get("value")

    def screenshot(self) -> bytes:
        """PNG of the page as it is now."""
        return base64.b64decode(self.send("Page.captureScreenshot", format="png")["data"])

    def close(self) -> None:
        if self._ws is not None:
            try:
                self._ws.close()
            except Exception:
                pass
            self._ws = None
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> "HeadlessChromium":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def screenshot(url: str, path, wait: float = 20.0) -> None:
    """Open ``url`` in headless Chromium, wait ``wait`` s for the scene, save a PNG at ``path``."""
    with HeadlessChromium() as b:
        b.open(url)
        time.sleep(wait)
        # viser's "software WebGL" notice covers the view: close it (software rendering is the point here)
        b.evaluate("document.querySelectorAll('.mantine-Notification-closeButton').forEach(b => b.click())")
        time.sleep(1.0)
        png = b.screenshot()
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(png)
