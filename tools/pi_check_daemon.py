"""Start a daemon command and check it as systemd and a laptop would (tools/pi_check.sh).

    python tools/pi_check_daemon.py --pub tcp://127.0.0.1:P --ctl tcp://127.0.0.1:Q \
        --notify /path/notify [--notify-as /run/x/notify] [--seconds 20] -- COMMAND...

Binds an sd_notify socket (imud/daemon/sdnotify.py; the daemon gets NOTIFY_SOCKET and
WATCHDOG_USEC of WatchdogSec=10 in its environment from the caller), starts
COMMAND in a session of its own, and measures from that moment: READY=1, the
first published sample received here over ZeroMQ, then ``--seconds`` of
stream. It checks what a subscriber decodes (every raw, orientation and motion
row in sequence without a gap, quaternions of unit norm, finite values, the
rate near the device's), the control socket (ping, status), the watchdog pings
(every WatchdogSec/2 or sooner), the resident memory of the process (read from
/proc here: under qemu-user that is the emulator's, translated code included),
then SIGTERM: STOPPING=1 and exit status 0 within TimeoutStopSec. Prints one
``check:`` line per check and a JSON summary line; exit 0 when all pass.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from imud import procfs, wire  # noqa: E402
from imud.client import Control, Subscriber  # noqa: E402
from imud.errors import ImudError  # noqa: E402

STOP_TIMEOUT_S = 10.0  # systemd/imud.service TimeoutStopSec


class Checks:
    def __init__(self):
        self.failed = []

    def __call__(self, name: str, ok: bool, detail: str = "") -> bool:
        print(f"check: {'ok  ' if ok else 'FAIL'} {name}{': ' + detail if detail else ''}", flush=True)
        if not ok:
            self.failed.append(name)
        return ok


def notifications(sock: socket.socket, log: list, until: float) -> None:
    """Read sd_notify datagrams into ``log`` [(time, field)] until ``until`` (monotonic)."""
    while True:
        left = until - time.monotonic()
        if left <= 0:
            return
        sock.settimeout(min(left, 0.05))
        try:
            data = sock.recv(4096)
        except (socket.timeout, BlockingIOError):
            return
        now = time.monotonic()
        log.extend((now, f) for f in data.decode(errors="replace").split("\n") if f)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pub", required=True)
    ap.add_argument("--ctl", required=True)
    ap.add_argument("--notify", required=True, help="path to bind the sd_notify socket at")
    ap.add_argument("--seconds", type=float, default=20.0, help="stream to check after READY")
    ap.add_argument("--ready-timeout", type=float, default=600.0, help="TimeoutStartSec")
    ap.add_argument("--rate", type=float, default=250.0, help="the device's rate (Hz)")
    ap.add_argument("--watchdog", type=float, default=10.0,
                    help="WatchdogSec (the caller gives the daemon WATCHDOG_USEC of it)")
    ap.add_argument("--log", required=True, help="file for the daemon's output")
    ap.add_argument("--expect-compile", action="store_true",
                    help="a cold cache: the daemon compiles (in an imud warm child) before READY=1")
    ap.add_argument("command", nargs=argparse.REMAINDER)
    args = ap.parse_args()
    cmd = args.command[1:] if args.command[:1] == ["--"] else args.command
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))   # through the finally: daemon stopped
    check = Checks()
    summary: dict = {}

    Path(args.notify).unlink(missing_ok=True)
    ns = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    ns.bind(args.notify)
    os.chmod(args.notify, 0o777)   # the daemon runs as its own user
    notes: list = []
    sub = Subscriber(args.pub, topics=("imud/",))
    t0 = time.monotonic()
    with open(args.log, "wb") as logf:
        proc = subprocess.Popen(cmd, stdout=logf, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        # ---- start: READY=1 within TimeoutStartSec, first sample
        ready = first = None
        while ready is None and time.monotonic() - t0 < args.ready_timeout and proc.poll() is None:
            notifications(ns, notes, time.monotonic() + 0.2)
            ready = next((t for t, f in notes if f == "READY=1"), None)
        if not check("READY=1 within TimeoutStartSec", ready is not None,
                     f"{ready - t0:.2f} s after start" if ready else f"exit status {proc.poll()}"):
            return finish(check, summary, proc)
        summary["ready_s"] = round(ready - t0, 3)
        extends = [f for _, f in notes if f.startswith("EXTEND_TIMEOUT_USEC=")]
        if args.expect_compile:
            check("a compile before READY=1 extends the start timeout (EXTEND_TIMEOUT_USEC)",
                  bool(extends), f"{len(extends)} times, last STATUS: "
                  f"{next((f for _, f in reversed(notes) if f.startswith('STATUS=')), '-')}")
        per_topic: dict[str, list] = {}
        kinds: dict[str, int] = {}
        end = None
        noted = time.monotonic()
        while end is None or time.monotonic() < end:
            msg = sub.recv(timeout_ms=200)
            if time.monotonic() - noted > 0.1:   # keep up with the stream: look now and then
                noted = time.monotonic()
                notifications(ns, notes, noted + 0.001)
            if msg is None:
                if end is None and time.monotonic() - ready > 30:
                    break
                continue
            kinds[msg.kind] = kinds.get(msg.kind, 0) + 1
            if msg.rows is not None and not msg.last_value:
                if first is None:
                    first = msg.recv_ns / 1e9 if msg.recv_ns else time.monotonic()
                    end = time.monotonic() + args.seconds
                per_topic.setdefault(msg.topic, []).append(msg)
        if not check("first sample received over ZeroMQ", first is not None):
            return finish(check, summary, proc)
        summary["first_sample_s"] = round(first - t0, 3)
        summary["messages"] = kinds
        check_stream(check, per_topic, args.rate, args.seconds, summary)
        check("heartbeat and status messages", kinds.get("heartbeat", 0) > 0
              and kinds.get("status", 0) > 0, f"{kinds.get('heartbeat', 0)} heartbeats, "
              f"{kinds.get('status', 0)} status")

        # ---- control socket
        try:
            with Control(args.ctl, timeout_ms=5000) as ctl:
                pong = ctl.call("ping")
                st = ctl.call("status")
            dev = next(iter(st["devices"].values()))
            check("control: ping", pong.get("pong") is True, f"imud {pong.get('version')}")
            check("control: status", dev["state"] == "streaming" and dev["overruns"] == 0
                  and dev["seq_gaps"] == 0, f"{dev['device']} {dev['state']}, "
                  f"{dev['samples']} samples, {dev['overruns']} overruns, {dev['seq_gaps']} gaps, "
                  f"{dev['rate_hz']} Hz")
            summary["daemon_memory_mib"] = st["daemon"].get("memory_mib")
        except ImudError as exc:
            check("control socket answers", False, str(exc))
        summary["memory_mib"] = {k: round(v, 1) for k, v in procfs.memory_mib(proc.pid).items()}

        # ---- watchdog: pings every WatchdogSec/2 from READY on (read what is queued first)
        notifications(ns, notes, time.monotonic() + 0.2)
        pings = [t for t, f in notes if f == "WATCHDOG=1"]
        gaps = np.diff([ready] + pings + [time.monotonic()])
        check("watchdog pings within WatchdogSec", bool(pings) and gaps.max() < args.watchdog,
              f"{len(pings)} pings, longest gap {gaps.max():.1f} s (WatchdogSec={args.watchdog:g})")
    finally:
        # ---- stop as systemd does: SIGTERM, then wait up to TimeoutStopSec
        if proc.poll() is None:
            ts = time.monotonic()
            proc.send_signal(signal.SIGTERM)
            try:
                code = proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                code = proc.wait()
            notifications(ns, notes, time.monotonic() + 0.2)
            summary["stop_s"] = round(time.monotonic() - ts, 2)
            check("SIGTERM: STOPPING=1 and exit status 0 within TimeoutStopSec",
                  code == 0 and any(f == "STOPPING=1" for _, f in notes),
                  f"exit status {code} after {summary['stop_s']} s")
        sub.close()
        ns.close()
        Path(args.notify).unlink(missing_ok=True)
    return finish(check, summary, proc)


def check_stream(check, per_topic: dict, rate: float, seconds: float, summary: dict) -> None:
    """Every rows topic: sequence without a gap; orientation unit quaternions; finite rows."""
    by_kind = {}
    for topic, msgs in per_topic.items():
        kind = msgs[0].kind
        rows = np.concatenate([m.rows for m in msgs])
        seq = rows[:, 0]
        by_kind[kind] = (topic, rows, msgs)
        check(f"{topic}: decoded, columns {wire.KIND_NAMES[wire.KIND_CODES[kind]]}",
              msgs[0].columns[:len(wire.COLUMNS[wire.KIND_CODES[kind]])]
              == wire.COLUMNS[wire.KIND_CODES[kind]], f"{len(msgs)} messages, {len(rows)} rows")
        check(f"{topic}: sequence without a gap", bool(np.all(np.diff(seq) == 1)),
              f"seq {seq[0]:.0f}..{seq[-1]:.0f}")
    if "orientation" in by_kind:
        _, rows, msgs = by_kind["orientation"]
        q = rows[:, [msgs[0].columns.index(c) for c in ("qw", "qx", "qy", "qz")]]
        norm_err = np.abs(np.linalg.norm(q, axis=1) - 1.0)
        check("orientation: unit quaternions", bool(np.all(norm_err < 1e-9)),
              f"max |1 - |q|| = {norm_err.max():.1e}")
        t = rows[:, msgs[0].columns.index("t")]
        measured = (len(t) - 1) / (t[-1] - t[0])
        summary["rate_hz"] = round(measured, 2)
        check("orientation: time increases at the device's rate", bool(np.all(np.diff(t) > 0))
              and abs(measured / rate - 1) < 0.02, f"{measured:.2f} Hz over {t[-1] - t[0]:.1f} s")
    if "motion" in by_kind:
        _, rows, msgs = by_kind["motion"]
        cols = [msgs[0].columns.index(c) for c in ("vel_x", "vel_y", "vel_z", "path", "pos_e")]
        check("motion: finite velocity, path and position", bool(np.isfinite(rows[:, cols]).all()))
    received = sum(len(m.rows) for ms in per_topic.values() if ms[0].kind == "raw" for m in ms)
    check("raw: the client kept up with the stream", received >= 0.95 * rate * seconds,
          f"{received} samples in {seconds:g} s at {rate:g} Hz")


def finish(check, summary: dict, proc) -> int:
    summary["failed"] = check.failed
    summary["exit_status"] = proc.poll()
    print("summary: " + json.dumps(summary), flush=True)
    return 0 if not check.failed else 1


if __name__ == "__main__":
    sys.exit(main())
