"""imud monitor and imud pipe against a real ZeroMQ publisher (imud.publisher + imud.wire)."""

from __future__ import annotations

import json
import math
import os
import pty
import select
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zmq

from conftest import imud
from imud import wire
from imud.cli.monitor import MonitorState, render, SHOW, HIDE
from imud.schema import SEG_COLS

ORI = wire.COLUMNS[wire.ORIENTATION]
MOT = wire.COLUMNS[wire.MOTION]


def ori_rows(seq0, n, roll=0.5, pitch=-0.25, yaw=1.0):
    rows = np.zeros((n, len(ORI)))
    rows[:, 0] = seq0 + np.arange(n)
    rows[:, 1] = rows[:, 0] / 250.0
    rows[:, ORI.index("qw")] = 1.0
    rows[:, ORI.index("roll")] = roll
    rows[:, ORI.index("pitch")] = pitch
    rows[:, ORI.index("yaw")] = yaw
    return rows


def mot_rows(seq0, n, state=1.0, vel=(0.3, 0.4, 0.0), dist=(0.12, 0.0, 0.05)):
    rows = np.zeros((n, len(MOT)))
    rows[:, 0] = seq0 + np.arange(n)
    rows[:, 1] = rows[:, 0] / 250.0
    rows[:, MOT.index("state")] = state
    for i, a in enumerate("xyz"):
        rows[:, MOT.index(f"vel_{a}")] = vel[i]
        rows[:, MOT.index(f"dist_{a}")] = dist[i]
    rows[:, MOT.index("path")] = 0.13
    return rows


SEGMENT = {**{c: 0.0 for c in SEG_COLS}, "seg": 2.0, "duration": 1.5, "disp_zv_x": 0.4,
           "path_zv": 0.4, "device": "imu0"}


def status(name, rate):
    return {"device": name, "state": "streaming", "message": "", "rate_hz": rate,
            "nominal_rate_hz": 250.0, "overruns": 7, "seq_gaps": 3, "device_gaps": 1,
            "driver_dropped": 2, "reconnects": 0}


def frames(kind, device, topic_seq, *, rows=None, obj=None, ns=(0, 0)):
    if rows is not None:
        header = wire.encode_header(kind, 0, topic_seq, int(rows[0, 0]), rows.shape[0],
                                    rows.shape[1], ns[0], ns[1], time.monotonic_ns())
        return [wire.topic(device, kind), header, wire.encode_rows(rows)]
    header = wire.encode_header(kind, wire.FLAG_JSON, topic_seq, -1, 0, 0, ns[0], ns[1], 0)
    return [wire.topic(device, kind), header, wire.encode_json(obj)]


def test_render_from_decoded_messages():
    st = MonitorState()
    t0 = 10**12
    st.feed(wire.decode(frames(wire.HEARTBEAT, "_", 0, obj={"version": "0.1.0", "uptime_s": 12.0,
                                                             "devices": {"imu0": "streaming"}})), t0)
    st.feed(wire.decode(frames(wire.STATUS, "imu0", 0, obj=status("imu0", 249.5))), t0)
    for k in range(3):
        ns = (t0 + k * 40_000_000, t0 + k * 40_000_000 + 36_000_000)
        st.feed(wire.decode(frames(wire.ORIENTATION, "imu0", k, rows=ori_rows(10 * k, 10), ns=ns)),
                t0 + k * 40_000_000)
        st.feed(wire.decode(frames(wire.MOTION, "imu0", k, rows=mot_rows(10 * k, 10), ns=ns)),
                t0 + k * 40_000_000)
    st.feed(wire.decode(frames(wire.SEGMENT, "imu0", 0, obj=SEGMENT)), t0)
    text = "\n".join(render(st, "tcp://x:1", t0 + 100_000_000))
    assert "link: ok" in text and "daemon 0.1.0" in text
    assert "== imu0  [streaming]" in text
    assert "rate 249.5 Hz" in text and "overruns 7" in text and "seq gaps 3" in text
    assert "driver dropped 2" in text
    assert "MOTION" in text
    assert f"roll {math.degrees(0.5):+7.2f} deg" in text          # +28.65
    assert f"pitch {math.degrees(-0.25):+7.2f} deg" in text
    assert "velocity [+0.300 +0.400 +0.000] |0.500| m/s" in text
    assert "distance [+0.120 +0.000 +0.050] |0.130| m" in text
    assert "last segment #2: 1.50 s" in text and "|0.400| m" in text
    # received rate: 20 samples over the 80 ms between the first and last block
    assert "received 250.0" in text
    # the link goes after 3 s without a heartbeat, and the data age shows
    later = "\n".join(render(st, "tcp://x:1", t0 + 4_000_000_000))
    assert "no link (last heartbeat 4.0 s ago)" in later
    assert "no data for 4 s" in later


def test_odd_payloads_do_not_break_the_view():
    st = MonitorState()
    t0 = 10**12
    st.feed(wire.decode(frames(wire.STATUS, "imu0", 0, obj={"rate_hz": None, "state": "error"})), t0)
    bad = frames(wire.HEARTBEAT, "_", 0, obj={})
    bad[2] = b"[1, 2]"                                   # valid JSON, not an object
    st.feed(wire.decode(bad), t0)
    nan = mot_rows(0, 3)
    nan[:, 2:] = np.nan                                  # a NaN burst
    st.feed(wire.decode(frames(wire.MOTION, "imu0", 0, rows=nan, ns=(t0, t0))), t0)
    st.feed(wire.decode(frames(wire.SEGMENT, "imu0", 0, obj={"seg": 0, "disp_zv_x": float("nan")})), t0)
    text = "\n".join(render(st, "e", t0)) + "\n".join(render(st, "e", t0, compare=True))
    assert "[error]" in text and "velocity [ --  --  -- ] |--| m/s" in text
    assert "last segment #0" in text


def test_render_before_anything_arrives():
    text = "\n".join(render(MonitorState(), "tcp://x:1", 5))
    assert "no link (no heartbeat yet)" in text and "waiting for devices" in text


def test_compare_view_uses_the_common_time_base():
    st = MonitorState()
    t0 = 10**12
    # imu0 at 250 Hz up to t0 + 1 s; mti at 100 Hz up to t0 + 0.5 s, different values
    for name, rate, end_s, roll, vx in (("imu0", 250, 1.0, 0.1, 0.2), ("mti", 100, 0.5, 0.2, 0.3)):
        n = int(rate * end_s)
        # two blocks: first half with roll/vel 0, second with the values (to see which is picked)
        for half, (r, v) in enumerate(((0.0, 0.0), (roll, vx))):
            seq0 = half * n // 2
            ns = (t0 + int(seq0 / rate * 1e9), t0 + int((seq0 + n // 2 - 1) / rate * 1e9))
            st.feed(wire.decode(frames(wire.ORIENTATION, name, half, rows=ori_rows(seq0, n // 2, roll=r),
                                       ns=ns)), ns[1])
            st.feed(wire.decode(frames(wire.MOTION, name, half,
                                       rows=mot_rows(seq0, n // 2, vel=(v, 0, 0)), ns=ns)), ns[1])
    base = st.common_time()
    assert base == t0 + int(49 / 100 * 1e9)          # mti's last sample: the latest both reached
    lines = render(st, "e", base, compare=True)
    text = "\n".join(lines)
    assert "common time base" in text
    header = next(line for line in lines if "imu0" in line and "mti" in line)
    assert header.index("imu0") < header.index("mti")
    roll = next(line for line in lines if line.startswith("roll [deg]")).split()
    # imu0 at base (0.49 s) is still in its first half (ends 0.496 s): roll 0; mti in its second
    assert roll[-2:] == ["+0.00", f"{math.degrees(0.2):+.2f}"]
    vel = next(line for line in lines if line.startswith("vel_x")).split()
    assert vel[-2:] == ["+0.000", "+0.300"]
    lag = next(line for line in lines if line.startswith("lag")).split()
    assert float(lag[-1]) == 0.0 and float(lag[-2]) > 400      # imu0 is ahead by ~0.5 s


# ---------------------------------------------------------------- real sockets


class FakeDaemonPub(threading.Thread):
    """A real imud.publisher.Publisher on a free loopback port, fed like the daemon feeds it."""

    def __init__(self, devices=("imu0",)):
        super().__init__(daemon=True)
        self.devices = devices
        self.ready = threading.Event()
        self.stop = threading.Event()
        self.endpoint = None

    def run(self):
        from imud.publisher import Publisher
        ctx = zmq.Context()
        pub = Publisher(ctx, "tcp://127.0.0.1:*", 10000, devices=self.devices)
        self.endpoint = pub.endpoint
        self.ready.set()
        seq = 0
        k = 0
        try:
            while not self.stop.is_set():
                now = time.monotonic_ns()
                for name in self.devices:
                    ns = (now - 36_000_000, now)
                    pub.rows(name, wire.RAW, np.zeros((10, 11)), seq, *ns)
                    pub.rows(name, wire.ORIENTATION, ori_rows(seq, 10), seq, *ns)
                    pub.rows(name, wire.MOTION, mot_rows(seq, 10), seq, *ns)
                    if k % 5 == 0:
                        pub.json(name, wire.STATUS, status(name, 250.0), now)
                        pub.json(name, wire.SEGMENT, {**SEGMENT, "device": name}, now)
                if k % 5 == 0:
                    pub.json(wire.HEARTBEAT_DEVICE, wire.HEARTBEAT,
                             {"version": "test", "uptime_s": k * 0.04,
                              "devices": {n: "streaming" for n in self.devices}}, now)
                pub.poll_subscriptions()
                seq += 10
                k += 1
                time.sleep(0.04)
        finally:
            pub.close()
            ctx.term()


@pytest.fixture
def publisher():
    p = FakeDaemonPub(("imu0", "mti"))
    p.start()
    assert p.ready.wait(10)
    yield p
    p.stop.set()
    p.join(5)




def test_monitor_plain_frames_from_a_real_socket(publisher):
    r = imud("monitor", publisher.endpoint, "--frames", "3", "--interval", "0.5")
    assert r.returncode == 0, r.stderr
    last = "imud monitor " + r.stdout.split("imud monitor ")[-1]   # frames start with this header
    assert "\x1b[" not in r.stdout                 # not a terminal: no escapes
    assert "link: ok" in last, last
    assert "== imu0  [streaming]" in last and "== mti  [streaming]" in last
    assert f"roll {math.degrees(0.5):+7.2f} deg" in last
    assert "|0.500| m/s" in last and "last segment #2" in last


def test_monitor_compare_from_a_real_socket(publisher):
    r = imud("monitor", publisher.endpoint, "--compare", "--frames", "3", "--interval", "0.5")
    assert r.returncode == 0, r.stderr
    last = "imud monitor " + r.stdout.split("imud monitor ")[-1]   # frames start with this header
    assert "common time base" in last, last
    assert [line for line in last.splitlines() if line.startswith("|vel| [m/s]")][0].split()[-2:] == \
        ["0.500", "0.500"]


def test_monitor_on_a_terminal_redraws_in_place_and_restores_the_cursor(publisher):
    pid, fd = pty.fork()
    if pid == 0:   # child: stdout is the pty
        os.execv(sys.executable, [sys.executable, "-m", "imud", "monitor", publisher.endpoint,
                                  "--interval", "0.1"])
    out = tail = b""
    try:
        deadline = time.monotonic() + 30
        while b"link: ok" not in out and time.monotonic() < deadline:
            if select.select([fd], [], [], 0.5)[0]:
                out += os.read(fd, 65536)
        assert b"link: ok" in out
        os.kill(pid, signal.SIGINT)                     # Ctrl-C
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:              # until the pty closes
            try:
                if not select.select([fd], [], [], 5)[0]:
                    break
                chunk = os.read(fd, 65536)
            except OSError:                              # pty closed: child exited
                break
            if not chunk:
                break
            tail += chunk
    finally:
        deadline = time.monotonic() + 10
        while (done := os.waitpid(pid, os.WNOHANG))[0] == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        if done[0] == 0:                                 # still running: failed, clean up
            os.kill(pid, signal.SIGKILL)
            done = os.waitpid(pid, 0)
        os.close(fd)
    status_ = done[1]
    assert os.WIFEXITED(status_) and os.WEXITSTATUS(status_) == 0
    assert out.startswith(HIDE.encode())
    assert out.count(b"\x1b[H") >= 2                # redrawn in place, more than once
    assert SHOW.encode() in tail                     # cursor back
    assert b"Traceback" not in out + tail


def test_pipe_json_lines_from_a_real_socket(publisher):
    r = imud("pipe", publisher.endpoint, "-n", "40")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 40
    objs = [json.loads(line) for line in lines]
    assert all(next(iter(o)) == "topic" for o in objs)         # topic first, as gpspipe
    kinds = {o["topic"].split("/")[-1] for o in objs}
    assert {"raw", "orientation", "motion"} <= kinds
    ori = next(o for o in objs if o["topic"] == "imud/imu0/orientation")
    assert ori["roll"] == [0.5] * 10 and ori["n_rows"] == 10


def test_pipe_topic_filter(publisher):
    r = imud("pipe", publisher.endpoint, "-n", "5", "--topic", "imud/mti/motion", "--topic",
             "imud/_/")
    assert r.returncode == 0, r.stderr
    topics = {json.loads(line)["topic"] for line in r.stdout.splitlines()}
    assert topics <= {"imud/mti/motion", "imud/_/heartbeat"} and "imud/mti/motion" in topics


def test_pipe_exits_0_on_broken_pipe(publisher):
    p = subprocess.Popen([sys.executable, "-m", "imud", "pipe", publisher.endpoint],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = p.stdout.readline()
    assert json.loads(first)["topic"].startswith("imud/")
    p.stdout.close()                                  # like `| head -1`
    _, err = p.communicate(timeout=30)
    assert p.returncode == 0, err
    assert b"Traceback" not in err and b"BrokenPipe" not in err


def test_pipe_timeout_and_usage_errors():
    ctx = zmq.Context.instance()
    silent = ctx.socket(zmq.PUB)
    port = silent.bind_to_random_port("tcp://127.0.0.1")
    try:
        r = imud("pipe", f"tcp://127.0.0.1:{port}", "--timeout", "0.3")
        assert r.returncode == 1 and "no message" in r.stderr
        r = imud("pipe", f"tcp://127.0.0.1:{port}", "-n", "-1")
        assert r.returncode == 2 and "COUNT" in r.stderr
        for cmd in ("pipe", "monitor"):
            r = imud(cmd, "pi:5555")                    # no transport: one line, exit 2
            assert r.returncode == 2 and "not a usable ZeroMQ endpoint" in r.stderr
            assert "Traceback" not in r.stderr
    finally:
        silent.close(0)


@pytest.mark.parametrize("frame,vel,dist", [
    ("earth", "earth frame: x east, y north, z up", "earth frame E N U"),
    ("sensor", "sensor frame: the sensor's x y z", "sensor frame"),
    ("planar", "sensor frame (planar", "ground plane: x east, y north"),
])
def test_the_view_says_in_which_frame_each_vector_is(frame, vel, dist):
    """The monitor did not say in which frame velocity and distance are (issue 13)."""
    st = MonitorState()
    t0 = 10**12
    st.feed(wire.decode(frames(wire.STATUS, "imu0", 0, obj={**status("imu0", 250.0),
                                                             "snapshot": {"frame": frame}})), t0)
    st.feed(wire.decode(frames(wire.MOTION, "imu0", 0, rows=mot_rows(0, 5), ns=(t0, t0))), t0)
    text = "\n".join(render(st, "e", t0))
    assert f"|0.500| m/s ({vel}" in text and f"|0.130| m ({dist}" in text
    assert "(ZYX, sensor to earth ENU)" in text
    assert f"imu0 {vel}" in "\n".join(render(st, "e", t0, compare=True))
