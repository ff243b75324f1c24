"""Wake-up latency of this machine: one thread hands a sample to another.

The daemon's hot path is a chain of such hand-offs (driver thread -> eventfd
-> consumer -> ZeroMQ I/O thread -> subscriber). This measures one hand-off
without any of the daemon's work, in jitted code that holds no GIL: a timer
thread at each rate sleeps to its next tick, stamps the time and signals an
eventfd; a waiter thread wakes on it and takes the stamp. Two pairs run at
once in the same window, one pair on a single CPU (what daemon.cpu does), one
pair left to the scheduler, so the ratio between them is the figure:

    python tools/bench_wake.py --duration 60

"timer late" is the sleeper's own lateness behind its tick, "hand-off" the
time from the stamp to the waiter running.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from imud.native import eventfd_signal, eventfd_wait, now_ns, sleep_until_ns  # noqa: E402


@njit(cache=True, nogil=True)
def ticker(fd, period_ns, t0, stamps, late):
    ts = np.zeros(2, np.int64)
    one = np.ones(1, np.int64)
    for k in range(stamps.shape[0]):
        due = t0 + (k + 1) * period_ns
        sleep_until_ns(due, ts)
        t = now_ns(ts)
        late[k] = t - due
        stamps[k] = t
        eventfd_signal(fd, one)


@njit(cache=True, nogil=True)
def waiter(fd, stamps, hop):
    ts = np.zeros(2, np.int64)
    scratch = np.zeros(1, np.int64)
    k = 0
    while k < stamps.shape[0]:
        eventfd_wait(fd, 1000, scratch)
        t = now_ns(ts)
        while k < stamps.shape[0] and stamps[k] != 0:
            hop[k] = t - stamps[k]
            k += 1


def on(cpus, fn, *args):
    """Run ``fn`` in a thread placed on ``cpus`` (None: anywhere)."""
    def body():
        if cpus is not None:
            os.sched_setaffinity(0, cpus)
        fn(*args)
    return threading.Thread(target=body)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=30.0, help="s of each pair")
    ap.add_argument("--rate", type=float, default=250.0, help="hand-offs per second and pair")
    args = ap.parse_args()
    n = int(args.duration * args.rate)
    one_cpu = {max(os.sched_getaffinity(0))}
    # compile (or load from the cache) before anything is timed
    warm = np.zeros(1, np.int64)
    fd = os.eventfd(0)
    ticker(fd, 1000, now_ns(np.zeros(2, np.int64)), warm.copy(), warm.copy())
    waiter(fd, np.ones(1, np.int64), warm.copy())
    os.close(fd)
    pairs = {}
    threads = []
    t0 = now_ns(np.zeros(2, np.int64)) + 100_000_000
    period = int(1e9 / args.rate)
    for i, (name, cpus) in enumerate(((f"one CPU ({min(one_cpu)})", one_cpu),
                                      ("scheduler's choice", None))):
        fd = os.eventfd(0)
        stamps, late, hop = (np.zeros(n, np.int64) for _ in range(3))
        start = t0 + i * period // 2      # half a period apart: the pairs never wake together
        threads += [on(cpus, ticker, fd, period, start, stamps, late),
                    on(cpus, waiter, fd, stamps, hop)]
        pairs[name] = (fd, late, hop)
    print(f"bench_wake on {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}: two pairs at "
          f"{args.rate:g} Hz for {args.duration:g} s, at the same time")
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    p99 = {}
    for name, (fd, late, hop) in pairs.items():
        os.close(fd)
        for what, a in (("timer late", late), ("hand-off  ", hop)):
            ms = a / 1e6
            print(f"  {name:20s} {what} p50 {np.median(ms):.3f} ms  p99 "
                  f"{np.percentile(ms, 99):.3f} ms  max {ms.max():.3f} ms  "
                  f"> 1 ms: {np.mean(ms > 1) * 100:.2f} %")
        p99[name] = np.percentile(hop, 99)
    a, b = p99.values()
    print(f"  hand-off p99, scheduler's choice / one CPU = {b / a:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
