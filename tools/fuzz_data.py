"""Hostile peers on the data socket of a real daemon, and what a healthy subscriber sees.

    python tools/fuzz_data.py [-n N] [--seconds S]     # default 10**6 flood messages, 10 s

The daemon runs as a subprocess on two fake devices (250 Hz, 100 Hz), as
`imud run` runs. A healthy subscriber of imud/imu0/motion measures, for every
fresh (not re-sent) message, the time from the driver's receive of its oldest
sample to its arrival, and the longest wait between two fresh messages. Then,
each from peer processes of their own:

- flood: one XSUB peer sends SUBSCRIBE "" as fast as it can (up to N
  messages or S seconds);
- large: 38 subscriptions of 1 MiB, each on a new connection;
- distinct: one peer subscribes to N/10 different 100-byte prefixes (libzmq
  would keep each in its trie, ~50 bytes per byte of prefix, until the peer
  leaves; the gate in front of it, imud.gate, lets only the topics' prefixes
  through);
- swarm: 100 peers at once, each flooding SUBSCRIBE "" and short distinct
  prefixes;
- garbage: 200 connections sending random bytes, a ZMTP greeting then
  random bytes, or a frame header claiming 2**60 bytes;
- churn: 1000 subscribers that connect, subscribe and leave.

Failures: a fresh row later than 100 ms after its sample during any of them
(the longest wait between two fresh messages is printed too; it also holds
the machine's own scheduling of the fake device's thread), the daemon's memory growing by more than 100 MB
(the resident size is sampled every 0.1 s), the daemon dying or no longer
answering. Printed per phase: messages sent, rate, the latency figures, the
daemon's memory before/peak/after and CPU, the publisher's counters.
"""

from __future__ import annotations

import math
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fuzzing import PROGRESS_S, Campaign, parse, report  # noqa: E402

from imud.client import Control, Subscriber  # noqa: E402
from imud.harness import DaemonProc  # noqa: E402
from imud.procfs import cpu_seconds, memory_mib  # noqa: E402

LATE_NS = 100_000_000
MEMORY_MB = 100.0

PEER = Path(__file__).resolve().parent / "hostile_peer.py"


def rss_mb(pid: int) -> float:
    return memory_mib(pid).get("VmRSS", math.nan)


class Healthy(threading.Thread):
    """A subscriber of one motion topic: the worst latency and gap of fresh rows in a window."""

    def __init__(self, endpoint: str):
        super().__init__(daemon=True)
        self.sub = Subscriber(endpoint, topics=("imud/imu0/motion",))
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.latest_ns = 0     # latency of the last fresh message
        self.reset()

    def reset(self):
        with self.lock:
            self.n = 0
            self.worst_ns = 0
            self.worst_gap_ns = 0
            self.last_ns = time.monotonic_ns()

    def settled(self, timeout: float = 10.0) -> None:
        """Until fresh rows arrive on time again (what a phase delayed is counted in it)."""
        deadline = time.monotonic() + timeout
        n = self.n
        while time.monotonic() < deadline and not (self.n > n and self.latest_ns < 10_000_000):
            time.sleep(0.05)

    def run(self):
        while not self.stop.is_set():
            m = self.sub.recv(50)
            now = time.monotonic_ns()
            with self.lock:
                if m is not None and not m.last_value:
                    self.n += 1
                    self.latest_ns = m.recv_ns - m.host_ns_first
                    self.worst_ns = max(self.worst_ns, self.latest_ns)
                    self.worst_gap_ns = max(self.worst_gap_ns, now - self.last_ns)
                    self.last_ns = now
                else:
                    self.worst_gap_ns = max(self.worst_gap_ns, now - self.last_ns)

    def take(self) -> dict:
        with self.lock:
            out = {"fresh": self.n, "worst_ms": self.worst_ns / 1e6,
                   "worst_gap_ms": self.worst_gap_ns / 1e6}
        self.reset()
        return out


def phase(camp, name, d, healthy, ctl, mode, n, seconds, late_ms=LATE_NS / 1e6,
          memory_mb=MEMORY_MB):
    """Run one hostile peer to its end; one case per message or connection it sent."""
    pid = d.proc.pid
    healthy.take()
    pub0 = ctl.call("status")["daemon"]["publisher"]
    rss0, cpu0, t0 = rss_mb(pid), cpu_seconds(pid), time.monotonic()
    peer = subprocess.Popen([sys.executable, str(PEER), mode, d.pub, str(n), str(seconds)],
                            stdout=subprocess.PIPE, text=True)
    peak = rss0
    while peer.poll() is None:
        time.sleep(0.1)
        if d.proc.poll() is not None:
            break
        peak = max(peak, rss_mb(pid))
    sent = int((peer.stdout.read() or "0").split()[0] or 0)
    healthy.settled()
    if d.proc.poll() is not None:
        camp.fail(name, f"daemon died (exit {d.proc.returncode})")
        return
    dt = time.monotonic() - t0
    after, cpu = rss_mb(pid), (cpu_seconds(pid) - cpu0) / dt
    pub1 = ctl.call("status")["daemon"]["publisher"]
    seen = healthy.take()
    camp.result.cases += max(sent, 1)
    camp.result.figures[name] = {"sent": sent, "seconds": dt, **seen, "rss_before_mb": rss0,
                                 "rss_peak_mb": peak, "rss_after_mb": after, "cpu": cpu,
                                 "subscriptions": pub1["subscriptions"] - pub0["subscriptions"],
                                 "last_value_sends": pub1["last_value_sends"] - pub0["last_value_sends"]}
    camp.result.notes[name] = (
        f"{sent} sent in {dt:.1f} s ({sent / dt:.0f}/s); healthy subscriber: {seen['fresh']} fresh "
        f"messages, worst latency {seen['worst_ms']:.1f} ms, longest wait {seen['worst_gap_ms']:.1f} ms; "
        f"daemon {rss0:.0f} MB -> peak {peak:.0f} MB -> {after:.0f} MB, CPU {100 * cpu:.0f} %; "
        f"subscriptions +{pub1['subscriptions'] - pub0['subscriptions']}, "
        f"last-value sends +{pub1['last_value_sends'] - pub0['last_value_sends']}")
    problems = []
    if seen["worst_ms"] > late_ms:
        problems.append(f"late: fresh rows {seen['worst_ms']:.1f} ms after their sample "
                        f"(longest wait {seen['worst_gap_ms']:.1f} ms)")
    if peak - rss0 > memory_mb:
        problems.append(f"memory: {rss0:.0f} MB -> {peak:.0f} MB")
    for p in problems:
        camp.fail(name, p)


def run(n: int, seconds: float = 10.0, late_ms: float = LATE_NS / 1e6,
        memory_mb: float = MEMORY_MB):
    """The phases of the module docstring; ``n`` flood messages (the other phases scale
    with it up to their sizes there)."""
    camp = Campaign("data socket peers")
    lim = {"late_ms": late_ms, "memory_mb": memory_mb}
    devices = [{"name": "imu0", "kind": "fake", "rate_hz": 250.0},
               {"name": "imu1", "kind": "fake", "rate_hz": 100.0}]
    with tempfile.TemporaryDirectory(prefix="fuzz-data-") as tmp, \
            DaemonProc.running(Path(tmp), devices, {"log_level": "warning"}) as d:
        healthy = None
        try:
            ctl = Control(d.ctl, timeout_ms=5000)
            healthy = Healthy(d.pub)
            healthy.start()
            time.sleep(1.0)
            phase(camp, "idle", d, healthy, ctl, "churn", 0, 0.0, **lim)
            phase(camp, "flood", d, healthy, ctl, "flood", n, seconds, **lim)
            phase(camp, "large", d, healthy, ctl, "large", 38, 60.0, **lim)
            phase(camp, "distinct", d, healthy, ctl, "distinct", max(1, n // 10), seconds, **lim)
            phase(camp, "swarm", d, healthy, ctl, "swarm", min(100, max(2, n // 1000)), seconds, **lim)
            phase(camp, "garbage", d, healthy, ctl, "garbage", min(200, max(3, n // 100)), 60.0, **lim)
            phase(camp, "churn", d, healthy, ctl, "churn", min(1000, max(3, n // 100)), 120.0, **lim)
            camp.case("answers after", lambda: None if ctl.call("ping")["pong"] else "no pong")
        finally:
            if healthy is not None:
                healthy.stop.set()
                healthy.join(2)
                healthy.sub.close()
    return camp.done()


if __name__ == "__main__":
    import argparse
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("-n", type=int, default=10 ** 6, help="flood messages (default 10**6)")
    p.add_argument("--seconds", type=float, default=10.0, help="longest flood (default 10 s)")
    p.add_argument("--every", type=float, default=PROGRESS_S, metavar="S",
                   help=f"seconds between progress lines on stderr (default {PROGRESS_S:g})")
    args = parse(p)
    sys.exit(report(run(args.n, args.seconds)))
