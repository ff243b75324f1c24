"""The failures of the issue-18 campaign, each against a real daemon: the control socket
survives every request shape, set is all or nothing, a recording ends cleanly on a write
error and when its client dies, and every message says the device is simulated."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
import zmq
from helpers import LAUNCH, running_daemon
from imud.harness import wait_for

from imud import wire
from imud.client import Control, Subscriber
from imud.errors import ImudError
from imud.io.recording import read_recording, scan
from imud.procfs import memory_mib

REPO = Path(__file__).resolve().parents[2]
CALIBRATION = REPO / "config" / "calibration" / "thesis-phidgets-imu1-kuka.yaml"
DEVICES = [{"name": "imu0", "kind": "fake", "rate_hz": 250.0},
           {"name": "imu1", "kind": "fake", "rate_hz": 100.0,
            "core": {"calibration": str(CALIBRATION)}}]


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    with running_daemon(tmp_path_factory.mktemp("hostile"), DEVICES, {"log_level": "info"}) as d:
        yield d


def ask(endpoint: str, frames: list[bytes], timeout_ms: int = 5000) -> dict | None:
    ctx = zmq.Context.instance()
    s = ctx.socket(zmq.REQ)
    s.linger = 0
    s.connect(endpoint)
    try:
        s.send_multipart(frames)
        if not s.poll(timeout_ms):
            return None
        return json.loads(s.recv())
    finally:
        s.close(0)


def ping(d) -> bool:
    return Control(d.ctl, timeout_ms=3000).call("ping")["pong"]


@pytest.mark.parametrize("frames, says", [
    ([b'{"cmd":"ping"}', b""], "2 frames"),
    ([b"", b'{"cmd":"ping"}', b"x"], "3 frames"),
    ([b"[" * 100000], "request of 100000 bytes; at most 65536"),
    ([b"[" * 60000], "nested deeper than 16"),
    ([b'{"cmd":"ping","a":' + b"[" * 40 + b"]" * 40 + b"}"], "nested deeper than 16"),
    ([b'{"cmd":"ping","x":"' + b"a" * 70000 + b'"}'], "at most 65536"),
    ([b"\xff\xfe"], "not UTF-8 JSON"),
    ([b'{"cmd": 1}'], 'string "cmd"'),
    ([b'{"cmd":"set","params":{"n":' + b"1" + b"0" * 400 + b"}}"], "core.n: expected a number of magnitude"),
    ([b'{"cmd":"status","device":["imu0"]}'], "device: no device ['imu0']"),
    ([b'{"cmd":"reset","device":{"a":1}}'], "device: no device {'a': 1}"),
    ([b'{"cmd":"record_start","path":"a\\nb"}'], "without control characters"),
    ([b'{"cmd":"record_start","path":"x.imudrec","lease_s":1e9}'], "lease_s"),
])
def test_any_request_gets_one_line_error_and_the_socket_lives(daemon, frames, says):
    reply = ask(daemon.ctl, frames)
    assert reply is not None and reply["ok"] is False
    assert says in reply["error"] and "\n" not in reply["error"] and len(reply["error"]) < 400
    assert "internal error" not in reply["error"]
    assert ping(daemon)


def test_a_frame_beyond_1_mib_is_dropped_and_memory_stays(daemon):
    rss0 = memory_mib(daemon.proc.pid)["VmRSS"]
    ctx = zmq.Context.instance()
    dealers = []
    for _ in range(20):     # 20 x 2 MiB queued at once took 935 MB before
        s = ctx.socket(zmq.DEALER)
        s.linger = 0
        s.connect(daemon.ctl)
        s.send_multipart([b"", b"x" * (2 << 20)])
        dealers.append(s)
    time.sleep(1.0)
    assert ask(daemon.ctl, [b'{"cmd":"ping"}'])["pong"]
    assert memory_mib(daemon.proc.pid)["VmRSS"] - rss0 < 50
    for s in dealers:
        assert not s.poll(100)      # no answer: the connection was closed
        s.close(0)


def test_set_is_all_or_nothing_across_two_devices(daemon):
    ctl = Control(daemon.ctl)
    before = {d["name"]: d["core"] for d in ctl.call("devices")["devices"]}
    # calibration may stay as it is on imu0 ("") but not on imu1, which has a file
    with pytest.raises(ImudError, match="calibration: cannot be changed at run time"):
        ctl.call("set", params={"calibration": "", "beta": 0.5})
    with pytest.raises(ImudError, match="core.n"):
        ctl.call("set", params={"beta": 0.5, "n": 10 ** 400})
    after = {d["name"]: d["core"] for d in ctl.call("devices")["devices"]}
    assert after == before and after["imu0"]["beta"] != 0.5
    ctl.call("set", params={"beta": 0.07})                 # a valid one changes both
    assert {d["core"]["beta"] for d in ctl.call("devices")["devices"]} == {0.07}


def test_every_message_says_its_device_is_simulated(daemon):
    seen = {}
    with Subscriber(daemon.pub) as sub:
        deadline = time.monotonic() + 10
        while len(seen) < 5 and time.monotonic() < deadline:
            m = sub.recv(500)
            if m is not None:
                seen[m.kind] = m
    assert {"raw", "orientation", "motion", "status", "heartbeat"} <= set(seen)
    assert all(m.simulated for m in seen.values())
    assert seen["status"].data["simulated"] is True and seen["status"].data["implausible"] == 0
    assert seen["heartbeat"].data["simulated"] == {"imu0": True, "imu1": True}
    assert "SIMULATED" in daemon.stderr()
    devices = Control(daemon.ctl).call("devices")["devices"]
    assert all(d["simulated"] for d in devices)
    assert seen["raw"].to_dict()["simulated"] is True
    # a fake in real time is on the host clock too: both flags of protocol 2, bits apart
    motion = seen["motion"]
    both = wire.FLAG_T_HOST | wire.FLAG_SIMULATED
    assert motion.flags & both == both
    assert motion.utc is not None and motion.to_dict()["simulated"] is True


def test_a_write_error_ends_the_recording_at_once_and_says_so(daemon, tmp_path):
    """A full disk, as the file-size limit of the daemon's process (EFBIG) gives it."""
    ctl = Control(daemon.ctl)
    out = tmp_path / "full.imudrec"
    old = resource.prlimit(daemon.proc.pid, resource.RLIMIT_FSIZE)
    try:
        ctl.call("record_start", path=str(out))
        # the limit from the header on: it carries each core's state at the start
        # (core_start), kilobytes at rest but up to megabytes in a long motion
        resource.prlimit(daemon.proc.pid, resource.RLIMIT_FSIZE,
                         (out.stat().st_size + 60_000, old[1]))
        st = wait_for(lambda: ctl.call("status")["daemon"]["recording_error"] and ctl.call("status"),
                      20, "the write error reported")
    finally:
        resource.prlimit(daemon.proc.pid, resource.RLIMIT_FSIZE, old)
    error = st["daemon"]["recording_error"]
    assert "write failed" in error and st["daemon"]["recording"] is None
    assert all(s["recording_error"] == error for s in st["devices"].values())
    hb = wait_for(lambda: _heartbeat(daemon), 5, "a heartbeat")
    assert hb["recording_error"] == error and hb["recording"] is None
    assert "recording to" in daemon.stderr() and "ended: write failed" in daemon.stderr()
    reply = ctl.call("record_stop")          # the client gets the summary of what was written
    assert reply["ended"] == error and reply["summary"]["error"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = read_recording(out)
    assert {n: len(b) for n, (_, b) in got.items()} == reply["summary"]["samples"]
    with pytest.raises(ImudError, match="not recording"):
        ctl.call("record_stop")


def _heartbeat(d):
    """A heartbeat sent from now on (not the last value a new subscriber is sent first)."""
    with Subscriber(d.pub, topics=("imud/_/heartbeat",)) as sub:
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline:
            m = sub.recv(1000)
            if m is not None and not m.last_value:
                return m.data
    return None


def test_killed_record_client_ends_its_recording_by_the_lease(daemon, tmp_path):
    out = tmp_path / "lease.imudrec"
    client = subprocess.Popen([sys.executable, str(LAUNCH), "record", str(out), "--ctl", daemon.ctl,
                               "--lease", "1.0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    ctl = Control(daemon.ctl)
    try:
        wait_for(lambda: ctl.call("status")["daemon"]["recording"] == str(out), 20, "recording")
        time.sleep(2.0)                          # renewed meanwhile: still recording
        assert ctl.call("status")["daemon"]["recording"] == str(out)
        client.send_signal(signal.SIGKILL)
        client.wait(10)
        t0 = time.monotonic()
        st = wait_for(lambda: ctl.call("status")["daemon"]["recording"] is None and ctl.call("status"),
                      10, "the recording ended")
        assert time.monotonic() - t0 < 4.0
        assert "lease of 1 s not renewed" in st["daemon"]["recording_error"]
        assert ctl.call("record_stop")["ended"]
    finally:
        if client.poll() is None:
            client.kill()
            client.wait()
        client.stdout.close()
        client.stderr.close()
    assert scan(out).complete


def test_detached_recording_goes_on_until_stop(daemon, tmp_path):
    out = tmp_path / "detached.imudrec"
    r = subprocess.run([sys.executable, str(LAUNCH), "record", str(out), "--ctl", daemon.ctl,
                        "--detach"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "imud record --stop" in r.stderr
    time.sleep(2.5)                              # no lease: nobody renews, it goes on
    assert Control(daemon.ctl).call("status")["daemon"]["recording"] == str(out)
    r = subprocess.run([sys.executable, str(LAUNCH), "record", "--stop", "--ctl", daemon.ctl],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "imu0:" in r.stdout and scan(out).complete
    assert os.path.getsize(out) > 1000


def test_control_thread_failure_stops_the_daemon():
    """Should the REP socket fail for good, the daemon exits 1 instead of serving on with
    its control port released."""
    from imud.daemon.control import ControlServer
    from imud.ring import Wake

    ctx = zmq.Context()
    wake = Wake()
    failed = []
    srv = ControlServer(ctx, "tcp://127.0.0.1:*", wake, on_fail=lambda: failed.append(1))
    srv._recv = lambda: (_ for _ in ()).throw(zmq.ZMQError(zmq.EFSM))
    srv.start()
    try:
        ask(srv.endpoint, [b'{"cmd":"ping"}'], 300)
        wait_for(lambda: failed, 5, "on_fail called")
    finally:
        srv.stop()
        wake.close()
        ctx.destroy(0)
