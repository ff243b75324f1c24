"""``imud web`` in a real browser: the daemon on two fake devices, imud web, headless Chromium.

The page must follow the stream: the roll/pitch/yaw it shows for a device
are those the daemon published for the sample the page says it shows (to
the page's rounding), that sample is at most half a second behind the
newest one published, and it moves on; every canvas (3-D view, plots) has
drawn its lines; a screenshot is saved. Without Chromium (Debian's
``chromium``; .ci/run installs it) the test skips and says why.
"""

from __future__ import annotations

import math
import re
import signal
import sys
import threading
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "daemon"))

from chromium import find_chromium  # noqa: E402
from helpers import DaemonProc  # noqa: E402
from imud.harness import start_web  # noqa: E402

from imud.client import Subscriber  # noqa: E402

pytest.importorskip("websockets", reason="imud web needs the web extra (pip install 'imud[web]')")

DEVICES = [{"name": "imu0", "kind": "fake", "rate_hz": 250.0, "trajectory": "demo", "realtime": True,
            "loop": True, "seed": 0},
           {"name": "imu1", "kind": "fake", "rate_hz": 100.0, "trajectory": "volksbot_circle", "realtime": True,
            "loop": True, "seed": 1}]

# the DOM as a person sees it: per device card the numbers and which sample they belong to
SHOWN = """Object.fromEntries([...document.querySelectorAll('section.device')].map(el => [el.dataset.device, {
  seq: Number(el.dataset.seq), roll: el.querySelector('.roll').textContent, pitch: el.querySelector('.pitch').textContent,
  yaw: el.querySelector('.yaw').textContent, health: el.querySelector('.health').textContent,
  state: el.querySelector('.state').textContent}]))"""

# per canvas: pixels near the colours the page draws with (series lines, box faces)
INK = """[...document.querySelectorAll('section.device canvas')].map(c => {
  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  const cols = [[211,47,47],[56,142,60],[25,118,210],[100,181,246],[129,199,132],[229,115,115]];
  let hit = 0;
  for (let i = 0; i < d.length; i += 4) {
    if (d[i+3] < 200) continue;
    for (const [r,g,b] of cols) if (Math.abs(d[i]-r) + Math.abs(d[i+1]-g) + Math.abs(d[i+2]-b) < 60) { hit++; break; }
  }
  return {device: c.closest('section').dataset.device, cls: c.className, w: c.width, h: c.height, hit};
})"""


class Recorder(threading.Thread):
    """The test's own subscriber: every orientation row the daemon published, by device and seq."""

    def __init__(self, endpoint: str):
        super().__init__(daemon=True)
        self.sub = Subscriber(endpoint, topics=("imud/",))
        self.rows: dict[str, dict[int, tuple]] = {}
        self.newest: dict[str, int] = {}
        self.lock = threading.Lock()
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            msg = self.sub.recv(timeout_ms=100)
            if msg is None or msg.kind != "orientation" or msg.rows is None:
                continue
            with self.lock:
                d = self.rows.setdefault(msg.device, {})
                for seq, r, p, y in zip(msg.column("seq"), msg.column("roll"), msg.column("pitch"), msg.column("yaw")):
                    d[int(seq)] = (r, p, y)
                self.newest[msg.device] = max(self.newest.get(msg.device, -1), int(msg.column("seq")[-1]))
                if len(d) > 20000:
                    for k in sorted(d)[:10000]:
                        del d[k]

    def published(self, device: str, seq: int, timeout: float = 2.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if seq in self.rows.get(device, {}):
                    return self.rows[device][seq]
            time.sleep(0.02)
        return None

    def close(self) -> None:
        self.stop.set()
        self.join(2)
        self.sub.close()


@pytest.fixture
def chromium():
    if find_chromium() is None:
        pytest.skip("Chromium is not installed (Debian: apt-get install chromium; .ci/run installs it), "
                    "so the browser test cannot run here")
    from chromium import Chromium

    with Chromium() as c:
        yield c


def test_page_follows_the_stream(tmp_path, chromium):
    daemon = DaemonProc(tmp_path, DEVICES)
    web = rec = None
    try:
        daemon.wait_ready()
        rec = Recorder(daemon.pub)
        rec.start()
        web, url = start_web(daemon.pub, tmp_path / "web.stderr")
        chromium.goto(url)
        chromium.wait_for("document.querySelectorAll('section.device[data-seq]').length == 2", timeout=30)
        seen = {}
        for _ in range(3):
            shown = chromium.evaluate(SHOWN)
            with rec.lock:
                newest = dict(rec.newest)
            assert set(shown) == {"imu0", "imu1"}
            for dev, s in shown.items():
                rate = 250.0 if dev == "imu0" else 100.0
                pub = rec.published(dev, s["seq"])
                assert pub is not None, f"{dev}: the page shows sample {s['seq']}, which was never published"
                for name, value in zip(("roll", "pitch", "yaw"), pub):
                    assert float(s[name]) == pytest.approx(math.degrees(value), abs=0.006), (dev, name, s)
                # the page is at most half a second behind what the daemon had sent when the page was read
                assert newest[dev] - s["seq"] <= 0.5 * rate, (dev, newest[dev], s["seq"])
                assert re.search(r"rate \d+\.\d Hz \(nominal \d+\)", s["health"]), s["health"]
                assert s["state"] in ("rest", "MOTION")
                if dev in seen:
                    assert s["seq"] > seen[dev], f"{dev}: the page did not move on"
                seen[dev] = s["seq"]
            time.sleep(0.6)
        # a person watching picks the shortest window, so that the seconds since the page
        # opened fill the plots' width
        chromium.evaluate("(() => { const s = document.querySelector('#window'); s.value = '30'; "
                          "s.dispatchEvent(new Event('change')); return true; })()")
        chromium.wait_for("imud.stats.lagRecv.length > 20", timeout=10)
        time.sleep(2.0)
        ink = chromium.evaluate(INK)
        assert len(ink) == 12, ink        # per device: the 3-D view and five plots
        blank = [c for c in ink if c["hit"] < 30]
        assert not blank, f"canvases without drawn lines: {blank}"
        shot = tmp_path / "imud-web.png"
        chromium.screenshot(shot)
        assert shot.stat().st_size > 20000
        print(f"screenshot: {shot}")
        web.send_signal(signal.SIGTERM)
        assert web.wait(10) == 0
    finally:
        if web is not None and web.poll() is None:
            web.kill()
            web.wait()
        if rec is not None:
            rec.close()
        daemon.stop()
