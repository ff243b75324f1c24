"""Fuzz the control socket of a real daemon: every request shape, size and depth.

    python tools/fuzz_control.py [-n N] [--seed S]     # default 5000 requests

A daemon runs in this process on two fake devices (the second with a
calibration file, so one key of ``set`` may change on one device and not on
the other), with its real REP socket on loopback. Requests: every command
with arguments of every type and range (10**400, NaN, lists and objects as
``device``, unknown keys, ``{"calibration": "", "beta": 0.5}``), random
JSON and non-JSON bytes, invalid UTF-8, JSON nested 10**5 deep, 70 kB
requests, multi-part requests and empty frames, and now and then a 2 MiB
frame. Each request must get, within 5 s, one JSON object with a boolean
``ok`` (and a one-line ``error`` without "internal error" when false); a 2 MiB
frame must get none and leave the socket serving. After a refused ``set``
no device's parameters changed. At the end the daemon still answers and
still publishes fresh rows, and no thread died.
"""

from __future__ import annotations

import json
import logging
import os
import random
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fuzzing import REPO, Campaign, arguments, outcome, report  # noqa: E402

import zmq  # noqa: E402

from imud.client import Subscriber  # noqa: E402
from imud.config import config_from_dict  # noqa: E402
from imud.core.params import CoreParams  # noqa: E402
from imud.daemon import Daemon  # noqa: E402
from imud.daemon.commands import COMMANDS  # noqa: E402
from imud.harness import free_port, wait_for  # noqa: E402

CALIBRATION = REPO / "config" / "calibration" / "thesis-phidgets-imu1-kuka.yaml"
KEYS = [f.name for f in CoreParams.__dataclass_fields__.values()]
HOSTILE = [10 ** 400, -10 ** 400, 2 ** 63, -1, 0, 1, 0.5, 1e308, -1e-300, True, False, None,
           "", "x" * 3000, "imu0", "imu1", "imu0\n", ["imu0"], {"a": "imu0"}, [], {},
           [[[[1]]]], "default", "nan", 1e400]


class LiveDaemon:
    """A Daemon on two fake devices in a thread of this process."""

    def __init__(self, workdir: Path):
        self.pub, self.ctl = (f"tcp://127.0.0.1:{free_port()}" for _ in range(2))
        cfg = config_from_dict({
            "devices": [{"name": "imu0", "kind": "fake", "rate_hz": 250.0},
                        {"name": "imu1", "kind": "fake", "rate_hz": 100.0,
                         "core": {"calibration": str(CALIBRATION)}}],
            "daemon": {"pub_endpoint": self.pub, "ctl_endpoint": self.ctl, "log_level": "error",
                       "cpu": None}}, "<fuzz>")
        self.d = Daemon(cfg)
        self.thread = threading.Thread(target=self.d.run, kwargs={"install_signals": False},
                                       daemon=True)
        self.thread.start()
        self.ctx = zmq.Context()
        wait_for(lambda: self.d.control is not None and self.d.control._thread.is_alive(), 120,
                 "the daemon's control socket", every=0.1)
        self.sock = None

    def params(self):
        return [r.core.params for r in self.d.runners]

    def socket(self):
        if self.sock is None:
            self.sock = self.ctx.socket(zmq.REQ)
            self.sock.linger = 0
            self.sock.connect(self.ctl)
        return self.sock

    def ask(self, frames: list[bytes], timeout_s: float = 5.0) -> bytes | None:
        s = self.socket()
        s.send_multipart(frames)
        if not s.poll(int(timeout_s * 1000)):
            self.sock.close(0)      # a REQ without its reply cannot ask again
            self.sock = None
            return None
        return s.recv()

    def stop(self):
        if self.sock is not None:
            self.sock.close(0)
        self.ctx.destroy(0)
        self.d.stopping.set()
        self.thread.join(10)


def fuzzed_args(cmd: str, rng: random.Random) -> dict:
    args = {}
    if rng.random() < 0.4:
        args["device"] = rng.choice(["imu0", "imu1", "nope", *HOSTILE[:12], ["imu0"], {"x": 1}])
    if cmd == "set" or rng.random() < 0.1:
        r = rng.random()
        if r < 0.2:
            args["params"] = {"calibration": "", "beta": rng.choice([0.5, 0.05, -1])}
        elif r < 0.3:
            args["params"] = {"beta": 0.2, "n": rng.choice([10 ** 400, 50, 0, "x"])}
        elif r < 0.9:
            args["params"] = {rng.choice(KEYS + ["nope", ""]): rng.choice(HOSTILE + [0.1, 75, 100, "earth",
                                                                              "sensor", "6d"])
                              for _ in range(rng.randint(1, 4))}
        else:
            args["params"] = rng.choice(HOSTILE)
    if cmd == "record_start" or rng.random() < 0.05:
        args["path"] = rng.choice([f"rec{rng.randrange(10 ** 6)}.imudrec", "sub/dir/r.imudrec",
                                   "/proc/nope/x.imudrec", "", "\n", "a" * 5000, 123, None, ["x"],
                                   "bad\x00name"])
        if rng.random() < 0.5:
            args["lease_s"] = rng.choice([0.1, 1.0, 5.0, 0, -1, 1e9, "x", True, None])
    if cmd == "bias_capture" or rng.random() < 0.05:
        args["seconds"] = rng.choice([0.5, 2, 0, -1, 601, 1e400, "x", None, True, [1]])
    if rng.random() < 0.1:
        args[rng.choice(["extra", "", "cmd2", "x" * 100])] = rng.choice(HOSTILE)
    return args


def make_request(rng: random.Random) -> tuple[str, list[bytes], bool]:
    """(label, frames, expect a reply)."""
    r = rng.random()
    if r < 0.6:
        cmd = rng.choice(list(COMMANDS) + ["nope", "", "PING", "x" * 200])
        req = {"cmd": cmd, **fuzzed_args(cmd, rng)}
        try:
            body = json.dumps(req).encode()
        except (ValueError, OverflowError):
            body = repr(req).encode()
        return f"{str(req)[:100]}", [body], True
    if r < 0.75:
        base = bytearray(json.dumps({"cmd": rng.choice(list(COMMANDS))}).encode())
        for _ in range(rng.randint(1, 6)):
            pos = rng.randrange(len(base) + 1)
            base[pos:pos] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 4)))
        return f"bytes {bytes(base[:60])!r}", [bytes(base)], True
    if r < 0.83:
        body = rng.choice([b"[" * 100000, b"{\"cmd\":" * 50000, b'{"cmd":"ping","a":' + b"[" * 20 + b"]" * 20 + b"}",
                           b"", b"null", b"[]", b"\"ping\"", b"NaN", b"1e400", b'{"cmd": 1}',
                           b'{"cmd":"ping"}' + b" " * 70000, b"\xff\xfe{}", b'{"cmd":"ping","x":"' + b"a" * 70000 + b'"}'])
        return f"special {body[:40]!r} ({len(body)} bytes)", [body], True
    if r < 0.995:
        n = rng.randint(2, 5)
        frames = [b'{"cmd":"ping"}'] + [rng.choice([b"", b"{}", b"x" * 100]) for _ in range(n - 1)]
        rng.shuffle(frames)
        return f"{n} frames", frames, True
    return "2 MiB frame", [b"x" * (2 << 20)], False


def run(n: int, seed: int = 0):
    log = logging.getLogger("imud")
    level = log.level
    log.setLevel(logging.CRITICAL)   # the daemon's log lines are not the result
    try:
        return _run(n, seed)
    finally:
        log.setLevel(level)


def _run(n: int, seed: int):
    rng = random.Random(seed)
    camp = Campaign("control", limit_s=15.0, total=n + 3)
    old_cwd = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="fuzz-control-") as work:
        os.chdir(work)    # record_start's relative paths land here
        live = LiveDaemon(Path(work))
        try:
            def one(label, frames, want_reply):
                is_set = frames[0].startswith(b'{"cmd": "set"')
                before = live.params()
                raw = live.ask(frames, 5.0 if want_reply else 1.0)
                if not want_reply:
                    if raw is not None:
                        return "a frame above the maximum got a reply"
                    return None if live.ask([b'{"cmd":"ping"}']) else "socket dead after a 2 MiB frame"
                if raw is None:
                    return "no reply within 5 s"
                reply = json.loads(raw)
                if not isinstance(reply, dict) or not isinstance(reply.get("ok"), bool):
                    return f"reply is not an object with a boolean ok: {raw[:100]!r}"
                outcome("ok" if reply["ok"] else str(reply.get("error"))[:28])
                if not reply["ok"]:
                    err = reply.get("error")
                    if not isinstance(err, str) or "\n" in err or len(err) > 500:
                        return f"error is not one short line: {str(err)[:200]!r}"
                    if "internal error" in err:
                        return f"internal error: {err[:200]}"
                    if is_set and live.params() != before:
                        return "refused set changed a device's parameters"
                return None

            for _ in range(n):
                label, frames, want = make_request(rng)
                camp.case(label, one, label, frames, want)
            # the daemon is alive and well afterwards
            live.ask([b'{"cmd":"record_stop"}'])
            camp.case("ping after the campaign", lambda: None if live.ask([b'{"cmd":"ping"}']) else "no ping")
            camp.case("threads alive", lambda: None if live.thread.is_alive() and
                      live.d.control._thread.is_alive() and live.d._consumer.is_alive()
                      else "a daemon thread died")

            def fresh():
                with Subscriber(live.pub, topics=("imud/imu0/motion",)) as sub:
                    deadline = time.monotonic() + 5
                    while time.monotonic() < deadline:
                        m = sub.recv(500)
                        if m is not None and not m.last_value:
                            return None
                return "no fresh rows published"
            camp.case("still publishing", fresh)
        finally:
            live.stop()
            os.chdir(old_cwd)
    return camp.done()


if __name__ == "__main__":
    args = arguments(__doc__, 5000)
    sys.exit(report(run(args.n, args.seed)))
