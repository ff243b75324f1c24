"""Live benchmark: the daemon as a subprocess on fake devices, a real subscriber.

Prints, for fake devices at 250 Hz and 100 Hz together (real time):

- end-to-end latency, driver receive (the sample's host_ns, stamped in the
  driver thread) to subscriber receive (same host, CLOCK_MONOTONIC), for the
  raw topic and for the motion topic (after the core), p50/p99/max, taken
  per block from its oldest sample (the one that waited longest);
- CPU of the daemon process in % of one core (utime+stime from
  /proc/<pid>/stat over the measuring window), by thread, and its resident
  memory; beside it the CPU of a "wake floor" process in the same window (one
  Python thread per device rate sleeping to its next sample and waking an
  idle Python consumer thread: what those hand-offs cost in Python on this
  machine now) and the ratio daemon / floor, steadier than either on a
  shared machine;
- time from process start to the first published sample received, with a
  cold numba cache (a fresh NUMBA_CACHE_DIR) and then warm (same dir);
- loss: sequence gaps seen by the subscriber, ring overruns and sequence gaps
  the daemon counted, messages the PUB socket dropped (topic_seq gaps);

then a stress run with two devices at --stress-rate samples/s each.

The daemon puts all its threads on one CPU (daemon.cpu, default the last
one). The subscriber joins that CPU while it measures: a thread woken on a
core that is already running runs at once, while a wake across cores waits
until the other core runs, which on this VM is the ms tail (a jitted eventfd
hand-off between two threads: p99 ~1 ms across cores, ~0.06 ms on one).
--unpinned adds the same run with daemon.cpu null and the subscriber free,
as the baseline in the same command. In the stress run the subscriber keeps
to any CPU: it is Python, and at 2 x 5000 samples/s it needs more than the
daemon leaves of one core (on it, its backlog set the latency: p99 ~30 ms).

    python tools/bench_live.py                       # 60 s + 10 s stress
    python tools/bench_live.py --duration 600        # the 10-minute zero-loss run
    python tools/bench_live.py --unpinned            # also without daemon.cpu

Targets (issue 3): p99 < 2 ms, CPU < 5 % of one core, zero loss.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from imud.client import Control, Subscriber  # noqa: E402
from imud.daemon.threads import threads_on  # noqa: E402
from imud.harness import DaemonProc  # noqa: E402
from imud.procfs import cpu_seconds, memory_mib  # noqa: E402


def thread_cpu(pid: int) -> dict[str, float]:
    """CPU seconds per thread name (comm) of a process: imud-consumer, ZMQbg/..., python."""
    out: dict[str, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            comm = (task / "comm").read_text().strip()
            cpu = cpu_seconds(pid, thread=task.name)
        except OSError:     # the thread has ended
            continue
        out[comm] = out.get(comm, 0.0) + cpu
    return out


# The reference process measured in the same window as the daemon: a Python
# driver thread per rate sleeping to its next sample and waking a consumer
# thread that does nothing, i.e. what those thread hand-offs cost in Python on
# this machine right now. The daemon's own hot path is jitted and holds no GIL,
# so it can come in below this; the ratio daemon / floor still moves less with
# the machine's load than either alone.
WAKE_FLOOR = """
import sys, threading, time
import numpy, zmq
wake = threading.Event()
def driver(dt):
    t0, k = time.monotonic(), 0
    while True:
        k += 1
        d = t0 + k * dt - time.monotonic()
        if d > 0:
            time.sleep(d)
        wake.set()
for rate in map(float, sys.argv[1:]):
    threading.Thread(target=driver, args=(1.0 / rate,), daemon=True).start()
while True:
    wake.wait(0.1)
    wake.clear()
"""


ALL_CPUS = os.sched_getaffinity(0)


def start_daemon(tmp: Path, devices: list[dict], cache_dir: str, **daemon_keys) -> DaemonProc:
    """The daemon on ``devices`` with numba's cache in ``cache_dir`` (cold: a fresh one)."""
    return DaemonProc(tmp, devices, {"log_level": "warning", **daemon_keys},
                      env={"NUMBA_CACHE_DIR": cache_dir})


def fake(name: str, rate: float) -> dict:
    return {"name": name, "kind": "fake", "rate_hz": rate, "trajectory": "demo", "realtime": True}


def time_to_first_sample(tmp: Path, cache_dir: str) -> float:
    d = start_daemon(tmp, [fake("imu0", 250.0)], cache_dir)
    sub = Subscriber(d.pub, topics=("imud/imu0/raw",))
    try:
        while True:
            m = sub.recv(100)
            if m is not None:
                return time.monotonic() - d.started
            if d.proc.poll() is not None:
                raise SystemExit(f"daemon exited {d.proc.returncode}: {d.stderr()}")
            if time.monotonic() - d.started > 300:
                raise SystemExit("no sample within 300 s")
    finally:
        sub.close()
        d.stop()


def pct(a: np.ndarray, q: float) -> float:
    return float(np.percentile(a, q)) if len(a) else float("nan")


def measure(tmp: Path, cache_dir: str, devices: list[dict], duration: float, warmup: float = 2.0,
            join: bool = True, **daemon_keys) -> dict:
    """One run; ``join``: the subscriber moves to the daemon's CPU if the daemon has one."""
    d = start_daemon(tmp, devices, cache_dir, **daemon_keys)
    ref = subprocess.Popen([sys.executable, "-c", WAKE_FLOOR] + [str(x["rate_hz"]) for x in devices])
    sub = Subscriber(d.pub, topics=tuple(f"imud/{x['name']}/{k}" for x in devices
                                         for k in ("raw", "motion")))
    ctl = Control(d.ctl, timeout_ms=3000)
    try:
        try:
            d.wait_ready(timeout=300)
        except AssertionError as exc:
            raise SystemExit(str(exc)) from None
        daemon_cpus = os.sched_getaffinity(d.proc.pid)
        joined = join and len(daemon_cpus) == 1   # daemon.cpu (see the docstring)
        if joined:
            threads_on(daemon_cpus)
        t_end_warm = time.monotonic() + warmup
        while time.monotonic() < t_end_warm:
            sub.recv(50)
        lost0 = sub.lost
        cpu0, ref0, t0 = cpu_seconds(d.proc.pid), cpu_seconds(ref.pid), time.monotonic()
        threads0 = thread_cpu(d.proc.pid)
        lat = {"raw": [], "motion": [], "in daemon": []}
        seqs: dict[str, list] = {x["name"]: [] for x in devices}
        last_seq: dict[str, int] = {}
        gaps = {x["name"]: 0 for x in devices}
        t_stop = t0 + duration
        next_report = t0 + 60
        while time.monotonic() < t_stop:
            m = sub.recv(100)
            if m is None or m.last_value:
                continue
            lat[m.kind].append(m.recv_ns - m.host_ns_first)
            if m.kind == "motion":  # driver receive to the daemon's send, after the core
                lat["in daemon"].append(m.pub_ns - m.host_ns_first)
            if m.kind == "raw":
                s = m.rows[:, 0]
                prev = last_seq.get(m.device)
                n_miss = int(s[-1] - s[0]) + 1 - len(s)
                if prev is not None and s[0] > prev + 1:
                    n_miss += int(s[0] - prev - 1)
                gaps[m.device] += n_miss
                last_seq[m.device] = int(s[-1])
                seqs[m.device].append(len(s))
            if time.monotonic() > next_report:
                next_report += 60
                print(f"  ... {time.monotonic() - t0:.0f} s", flush=True)
        elapsed = time.monotonic() - t0
        cpu = (cpu_seconds(d.proc.pid) - cpu0) / elapsed * 100
        ref_cpu = (cpu_seconds(ref.pid) - ref0) / elapsed * 100
        threads = {k: (v - threads0.get(k, 0.0)) / elapsed * 100
                   for k, v in thread_cpu(d.proc.pid).items()}
        rss = memory_mib(d.proc.pid).get("VmRSS", math.nan)
        st = ctl.call("status")
        pub_drops = sub.lost - lost0
    finally:
        threads_on(ALL_CPUS)
        sub.close()
        ctl.close()
        stop_s = d.stop()
        ref.kill()
        ref.wait()
    res = {"daemon_cpus": sorted(daemon_cpus), "joined": joined, "elapsed": elapsed,
           "cpu_pct": cpu, "ref_cpu_pct": ref_cpu, "threads": threads, "rss_mib": rss,
           "pub_drops": pub_drops, "stop_s": stop_s, "devices": {}}
    for name, counts in seqs.items():
        s = st["devices"][name]
        res["devices"][name] = {"received": int(sum(counts)), "rate": sum(counts) / elapsed,
                                "sub_gaps": gaps[name], "overruns": s["overruns"],
                                "seq_gaps": s["seq_gaps"], "blocks": len(counts),
                                "rows_per_block": sum(counts) / max(1, len(counts))}
    for k, v in lat.items():
        a = np.array(v, dtype=np.int64) / 1e6
        res[f"lat_{k}"] = (pct(a, 50), pct(a, 99), float(a.max()) if len(a) else float("nan"), len(a))
    return res


def report(title: str, r: dict, targets: bool) -> bool:
    print(f"\n== {title} ({r['elapsed']:.0f} s)")
    ok = True
    for k, what in (("raw", "driver->subscriber, raw   "), ("motion", "driver->subscriber, motion"),
                    ("in daemon", "driver->PUB send,   motion")):
        p50, p99, mx, n = r[f"lat_{k}"]
        print(f"latency {what} p50 {p50:.3f} ms  p99 {p99:.3f} ms  max {mx:.3f} ms  ({n} messages)")
    cpus = r["daemon_cpus"]
    print(f"daemon threads on CPU {cpus[0]}, "
          + ("the subscriber's too" if r["joined"] else "the subscriber on any CPU")
          if len(cpus) == 1 else f"daemon and subscriber threads on any of CPUs {cpus}")
    print(f"daemon CPU {r['cpu_pct']:.2f} % of one core, RSS {r['rss_mib']:.1f} MiB, "
          f"SIGTERM to exit {r['stop_s']:.3f} s")
    print(f"  wake floor in the same window (a Python thread per device rate sleeping and waking "
          f"an idle Python consumer): {r['ref_cpu_pct']:.2f} %; daemon / floor = "
          f"{r['cpu_pct'] / r['ref_cpu_pct']:.2f}" if r["ref_cpu_pct"] > 0 else "")
    print("  by thread: " + ", ".join(f"{k} {v:.2f} %" for k, v in
                                      sorted(r["threads"].items(), key=lambda kv: -kv[1]) if v >= 0.05)
          + "  (python: the driver threads)")
    lost = r["pub_drops"]
    for name, d in r["devices"].items():
        print(f"  {name}: {d['received']} samples ({d['rate']:.1f}/s) in {d['blocks']} blocks "
              f"({d['rows_per_block']:.1f} rows/block); subscriber seq gaps {d['sub_gaps']}, "
              f"daemon overruns {d['overruns']}, daemon seq gaps {d['seq_gaps']}")
        lost += d["sub_gaps"] + d["overruns"] + d["seq_gaps"]
    print(f"  PUB drops seen by the subscriber: {r['pub_drops']}")
    print(f"  lost anything: {'NO' if lost == 0 else f'YES ({lost})'}")
    if targets:
        p99 = r["lat_motion"][1]
        print(f"  targets: p99 < 2 ms {'met' if p99 < 2 else 'MISSED'}, CPU < 5 % "
              f"{'met' if r['cpu_pct'] < 5 else 'MISSED'}, zero loss {'met' if lost == 0 else 'MISSED'}")
        ok = p99 < 2 and r["cpu_pct"] < 5 and lost == 0
    return ok and lost == 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="s of the 250+100 Hz run (600: 10 min)")
    ap.add_argument("--stress-rate", type=float, default=5000.0, help="samples/s per device in the stress run")
    ap.add_argument("--stress-duration", type=float, default=10.0, help="s of the stress run (0: skip)")
    ap.add_argument("--skip-startup", action="store_true", help="skip the cold/warm start timing")
    ap.add_argument("--batch-period", type=float, default=None, metavar="S",
                    help="also run the 250+100 Hz case with daemon.batch_period S (CPU vs latency)")
    ap.add_argument("--unpinned", action="store_true",
                    help="also run the 250+100 Hz case with daemon.cpu null (threads on any CPU)")
    args = ap.parse_args()
    print(f"imud bench_live on {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory(prefix="imud-bench-") as tmpd:
        tmp = Path(tmpd)
        cache = str(tmp / "numba-cache")
        if not args.skip_startup:
            cold = time_to_first_sample(tmp, cache)
            warm = time_to_first_sample(tmp, cache)
            print(f"start to first published sample: cold numba cache {cold:.2f} s, warm {warm:.2f} s")
        else:
            time_to_first_sample(tmp, cache)  # fill the cache
        nominal = [fake("imu0", 250.0), fake("imu1", 100.0)]
        ok = report("fake 250 Hz + fake 100 Hz, real time",
                    measure(tmp, cache, nominal, args.duration), True)
        if args.batch_period:
            report(f"fake 250 Hz + fake 100 Hz, daemon.batch_period {args.batch_period:g} s",
                   measure(tmp, cache, nominal, args.duration,
                           batch_period=args.batch_period), False)
        if args.unpinned:
            report("fake 250 Hz + fake 100 Hz, daemon.cpu null (the scheduler places the threads)",
                   measure(tmp, cache, nominal, args.duration,
                           cpu=None), False)
        if args.stress_duration > 0:
            rate = args.stress_rate
            ok &= report(f"stress: 2 fake devices at {rate:g} samples/s each",
                         measure(tmp, cache, [fake("s0", rate), fake("s1", rate)],
                                 args.stress_duration, join=False), False)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
