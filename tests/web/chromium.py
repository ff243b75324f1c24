"""Headless Chromium driven through the DevTools protocol (for the browser test and tools/bench_web.py).

Debian's ``chromium`` package; no driver binary and no selenium: the
DevTools protocol is JSON over a WebSocket, spoken here with the same
``websockets`` package ``imud web`` serves with. Flags as this machine
needs them (no sandbox as root, no GPU, no background connections, which
a closed network refuses).
"""

from __future__ import annotations

import base64
import itertools
import json
import re
import shutil
import subprocess
import tempfile
import threading
import time
import urllib.request

from imud.harness import stop_process

CANDIDATES = ("chromium", "chromium-browser", "google-chrome")
FLAGS = ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-default-apps", "--mute-audio", "--hide-scrollbars", "--remote-debugging-port=0",
         "--disable-background-timer-throttling", "--disable-renderer-backgrounding"]


def find_chromium() -> str | None:
    for name in CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


class Chromium:
    """One headless browser with one page; ``evaluate`` runs JavaScript in it."""

    def __init__(self, width: int = 1600, height: int = 1100, timeout: float = 30.0):
        from websockets.sync.client import connect

        exe = find_chromium()
        if exe is None:
            raise FileNotFoundError("no chromium on PATH")
        self.profile = tempfile.mkdtemp(prefix="imud-chromium-")
        self.proc = subprocess.Popen([exe, *FLAGS, f"--user-data-dir={self.profile}",
                                      f"--window-size={width},{height}", "about:blank"],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.log: list[str] = []
        deadline = time.monotonic() + timeout
        port = None
        while port is None:
            line = self.proc.stderr.readline()
            if not line:
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    self.close()
                    raise RuntimeError("chromium did not start: " + "".join(self.log[-20:]))
                continue
            self.log.append(line)
            m = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", line)
            if m:
                port = int(m.group(1))
        # the rest of its stderr must not fill the pipe and stall it
        threading.Thread(target=self.log.extend, args=(self.proc.stderr,), daemon=True).start()
        pages = []
        while not pages and time.monotonic() < deadline:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as r:
                pages = [p for p in json.load(r) if p.get("type") == "page"]
            time.sleep(0.05)
        self._conn = connect(pages[0]["webSocketDebuggerUrl"], max_size=None, open_timeout=timeout)
        self.ws = self._conn.__enter__()
        self.ids = itertools.count(1)
        self.call("Runtime.enable")
        self.call("Page.enable")

    def call(self, method: str, timeout: float = 30.0, **params) -> dict:
        """Send one DevTools command, return its result (events meanwhile are skipped)."""
        i = next(self.ids)
        self.ws.send(json.dumps({"id": i, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while True:
            reply = json.loads(self.ws.recv(timeout=max(0.01, deadline - time.monotonic())))
            if reply.get("id") == i:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def goto(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def evaluate(self, expression: str):
        """The JSON value of a JavaScript expression in the page (exceptions raise)."""
        res = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in res:
            raise RuntimeError(f"{expression[:60]}...: {res['exceptionDetails'].get('text')} "
                               f"{res['exceptionDetails'].get('exception', {}).get('description', '')}")
        return res["result"].get("value")

    def wait_for(self, expression: str, timeout: float = 30.0, poll: float = 0.1):
        """Until the expression is truthy; returns its value (TimeoutError otherwise)."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                value = self.evaluate(expression)
            except RuntimeError:
                value = None       # the page is still loading
            if value:
                return value
            if time.monotonic() > deadline:
                raise TimeoutError(f"not true within {timeout} s: {expression}")
            time.sleep(poll)

    def screenshot(self, path) -> None:
        data = self.call("Page.captureScreenshot", format="png", captureBeyondViewport=True)["data"]
        with open(path, "wb") as f:
            f.write(base64.b64decode(data))

    def close(self) -> None:
        try:
            if getattr(self, "ws", None) is not None:
                self._conn.__exit__(None, None, None)
        finally:
            stop_process(self.proc)
            shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# JavaScript: per canvas of the page, how many pixels differ from its corner
# pixel (the background) and how many distinct colours it holds
CANVAS_INK = """
[...document.querySelectorAll('canvas')].map(c => {
  const ctx = c.getContext('2d'); const w = c.width, h = c.height;
  if (!w || !h) return {w, h, ink: 0, colours: 0, cls: c.className};
  const d = ctx.getImageData(0, 0, w, h).data; const bg = [d[0], d[1], d[2], d[3]];
  let ink = 0; const colours = new Set();
  for (let i = 0; i < d.length; i += 4) {
    if (d[i] !== bg[0] || d[i+1] !== bg[1] || d[i+2] !== bg[2] || d[i+3] !== bg[3]) {
      ink++; if (colours.size < 64) colours.add((d[i] << 16) | (d[i+1] << 8) | d[i+2]);
    }
  }
  return {w, h, ink: ink / (w * h), colours: colours.size, cls: c.className,
          device: c.closest('[data-device]') ? c.closest('[data-device]').dataset.device : null};
})
"""
