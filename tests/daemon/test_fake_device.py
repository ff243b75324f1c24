"""The daemon on the real fake device (imud/devices/fake.py), as a subprocess.

Two devices play the thesis's KUKA moves once, as fast as the consumer takes
them, so they are over before the subscriber is even connected: what it gets
is the last-value answer, which must carry the segment report. A third
device plays the demo in real time through every fault the fake device has.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from imud.client import Control, Subscriber

from helpers import DaemonProc

DEVICES = [
    {"name": "lin", "kind": "fake", "rate_hz": 250.0, "trajectory": "kuka_linear",
     "realtime": False, "loop": False},
    {"name": "semi", "kind": "fake", "rate_hz": 100.0, "trajectory": "kuka_semicircle",
     "realtime": False, "loop": False},
    {"name": "faulty", "kind": "fake", "rate_hz": 250.0, "trajectory": "demo", "ring_capacity": 64,
     "nan_burst_at": 1.0, "time_jump_at": 2.0, "time_jump_by": 5.0,
     "disconnect_at": 3.0, "disconnect_for": 0.5, "stall_at": 4.5, "stall_for": 0.6},
]


@pytest.fixture(scope="module")
def fake(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fake")
    d = DaemonProc(tmp, DEVICES, {"status_period": 0.5})
    try:
        d.wait_ready()
        yield d
    finally:
        d.stop()


def collect(endpoint, topics, seconds):
    msgs = []
    with Subscriber(endpoint, topics=topics) as sub:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            m = sub.recv(50)
            if m is not None:
                msgs.append(m)
    return msgs


def test_kuka_moves_published_distance_and_late_subscriber(fake):
    ctl = Control(fake.ctl)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:  # fast playback: both over in a moment
        st = ctl.call("status")["devices"]
        if all(st[n]["segments"] >= 1 and st[n]["ring_fill"] == 0 for n in ("lin", "semi")):
            break
        time.sleep(0.2)
    msgs = collect(fake.pub, ("imud/lin/", "imud/semi/"), 1.0)
    segs = {m.device: m for m in msgs if m.kind == "segment"}
    assert set(segs) == {"lin", "semi"} and all(m.last_value for m in segs.values())
    lin = segs["lin"].data
    disp = np.array([lin["disp_zv_x"], lin["disp_zv_y"], lin["disp_zv_z"]])
    assert np.all(np.abs(disp - 0.4) < 0.05 * 0.4), disp
    semi = segs["semi"].data
    d = np.hypot(semi["disp_zv_x"], semi["disp_zv_y"])
    assert abs(d - 2.0) < 0.05 * 2.0, semi
    kinds = {(m.device, m.kind) for m in msgs}
    for dev in ("lin", "semi"):
        for kind in ("raw", "orientation", "motion", "status"):
            assert (dev, kind) in kinds


def test_fake_device_faults_leave_the_daemon_publishing(fake):
    ctl = Control(fake.ctl)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        st = ctl.call("status", device="faulty")["devices"]["faulty"]
        if st["samples"] > 6.0 * 250 - 200 and st["reconnects"] >= 1:
            break
        time.sleep(0.2)
    assert st["reconnects"] >= 1, st
    # the stall's backlog may or may not overrun the 64-sample ring (the jitted consumer
    # often keeps up; test_live.py forces one); every overrun is a counted gap either way
    assert st["seq_gaps"] >= st["overruns"], st
    assert st["core"] and sum(st["core"].values()) > 0
    msgs = collect(fake.pub, ("imud/faulty/",), 1.0)
    raw = [m for m in msgs if m.kind == "raw" and not m.last_value]
    ori = np.concatenate([m.rows for m in msgs if m.kind == "orientation" and not m.last_value])
    assert sum(len(m.rows) for m in raw) > 150          # still streaming at ~250 Hz
    assert np.isfinite(ori[:, 2:6]).all()               # NaN burst did not poison the filter
    assert any(m.kind == "status" for m in msgs)
