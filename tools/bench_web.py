"""Live view benchmark: publish-to-draw lag and frame rate of ``imud web`` in headless Chromium.

For one fake device (250 Hz) and then two (250 Hz and 100 Hz), all on this
host: the daemon as a subprocess, ``imud web`` as a subprocess, Debian's
Chromium headless on the page. The page takes, whenever a new sample
reaches the screen (numbers and 3-D view drawn), its wall clock minus

- the daemon's send time of that sample's message (``pub_ns``, CLOCK_MONOTONIC
  mapped to the wall clock by imud web on the same host): publish -> draw;
- the time imud web received it: receive -> draw (the part of the page and
  the WebSocket alone);

and counts its drawn frames (requestAnimationFrame callbacks that drew
something new). Printed per case: median and p99 of both lags, frames per
second, and the CPU of the imud web process over the window (% of one
core). Samples are drawn at most once per screen frame, so the lag is the
push interval (--push-rate) plus the wait for the next frame plus the work.

    python tools/bench_web.py                  # 20 s per case
    python tools/bench_web.py --duration 60
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests" / "web"))   # the browser the browser test drives

from chromium import Chromium, find_chromium  # noqa: E402

from imud.harness import DaemonProc, start_web, stop_process  # noqa: E402
from imud.procfs import cpu_seconds  # noqa: E402

RATES = (250.0, 100.0)


def case(n_devices: int, duration: float, warmup: float, tmp: Path) -> dict:
    devices = [{"name": f"imu{i}", "kind": "fake", "rate_hz": RATES[i], "trajectory": "demo", "realtime": True,
                "loop": True, "seed": i} for i in range(n_devices)]
    with DaemonProc.running(tmp, devices) as d:
        web, url = start_web(d.pub, tmp / "web.stderr")
        try:
            with Chromium() as c:
                c.goto(url)
                c.wait_for(f"document.querySelectorAll('section.device[data-seq]').length == {n_devices}", 60)
                time.sleep(warmup)
                c.evaluate("(() => { const s = imud.stats; s.lagPub = []; s.lagRecv = []; s.numMs = []; "
                           "s.plotMs = []; s.frames = 0; return 1; })()")
                cpu0, t0 = cpu_seconds(web.pid), time.monotonic()
                time.sleep(duration)
                stats = c.evaluate("({pub: imud.stats.lagPub, recv: imud.stats.lagRecv, frames: imud.stats.frames, "
                                   "num: imud.stats.numMs, plot: imud.stats.plotMs, lost: imud.lost})")
                cpu = (cpu_seconds(web.pid) - cpu0) / (time.monotonic() - t0)
        finally:
            stop_process(web)
    pub, recv = np.array(stats["pub"]), np.array(stats["recv"])
    return {"devices": n_devices, "n": len(pub), "fps": stats["frames"] / duration,
            "pub_p50": np.median(pub), "pub_p99": np.percentile(pub, 99),
            "recv_p50": np.median(recv), "recv_p99": np.percentile(recv, 99),
            "cpu": 100 * cpu, "lost": stats["lost"], "num_ms": np.median(stats["num"]),
            "plot_ms": np.median(stats["plot"])}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=20.0, help="seconds measured per case (default 20)")
    ap.add_argument("--warmup", type=float, default=3.0, help="seconds before measuring (default 3)")
    args = ap.parse_args()
    if find_chromium() is None:
        print("bench_web: no chromium on PATH (Debian: apt-get install chromium)", file=sys.stderr)
        return 2
    print(f"imud web in headless Chromium, {args.duration:g} s per case; lag in ms from the sample's "
          f"publish (daemon) / receive (imud web) to its draw in the page")
    print(f"{'devices':<22} {'samples drawn':>13} {'frames/s':>9} {'publish->draw p50':>18} {'p99':>7} "
          f"{'receive->draw p50':>18} {'p99':>7} {'imud web CPU':>13} {'lost':>5} {'numbers ms':>11} {'plots ms':>9}")
    for n in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            r = case(n, args.duration, args.warmup, Path(tmp))
        label = " + ".join(f"{RATES[i]:g} Hz" for i in range(n))
        print(f"{label:<22} {r['n']:>13} {r['fps']:>9.1f} {r['pub_p50']:>18.1f} {r['pub_p99']:>7.1f} "
              f"{r['recv_p50']:>18.1f} {r['recv_p99']:>7.1f} {r['cpu']:>12.1f}% {r['lost']:>5} {r['num_ms']:>11.2f} "
              f"{r['plot_ms']:>9.2f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
