"""The daemon as a real subprocess, a real ZeroMQ subscriber and control client.

One daemon runs two scripted devices (tests/daemon/testdev.py) in real time:
imu0 at 250 Hz with a NaN burst, a time jump and an unplug; imu1 at 100 Hz
with a 16-sample ring and a burst that overruns it. A stalled subscriber is
connected the whole time. The tests read what a collector received.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import zmq

from imud import wire
from imud.client import Control, Subscriber
from imud import schema
from imud.errors import ImudError

from helpers import DaemonProc
from imud.harness import wait_for

T_NAN, T_JUMP, T_UNPLUG, T_BURST = 1.5, 2.5, 3.5, 1.2
SCRIPT = {
    "imu0": {"speed": 1.0, "faults": [{"at": T_NAN, "kind": "nan", "n": 25},
                                      {"at": T_JUMP, "kind": "time_jump", "dt": 50.0},
                                      {"at": T_UNPLUG, "kind": "disconnect", "s": 0.4}]},
    "imu1": {"speed": 1.0, "faults": [{"at": T_BURST, "kind": "burst", "n": 3000}]},
}
DEVICES = [{"name": "imu0", "kind": "fake", "rate_hz": 250.0},
           {"name": "imu1", "kind": "fake", "rate_hz": 100.0, "ring_capacity": 16}]


class Collector(threading.Thread):
    def __init__(self, endpoint):
        super().__init__(daemon=True)
        self.endpoint = endpoint
        self.msgs: list = []
        self.lost = 0
        self.halt = threading.Event()
        self.ready = threading.Event()

    def run(self):
        sub = Subscriber(self.endpoint)
        self.ready.set()
        while not self.halt.is_set():
            m = sub.recv(50)
            if m is not None:
                self.msgs.append(m)
        self.lost = sub.lost
        sub.close()

    def of(self, topic):
        return [m for m in list(self.msgs) if m.topic == topic]

    def wait_for(self, pred, timeout=15.0, what="condition"):
        return wait_for(pred, timeout, what)


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("live")
    d = DaemonProc(tmp, DEVICES, {"status_period": 0.5}, script=SCRIPT)
    ctx = zmq.Context()
    stalled = Subscriber(d.pub, ctx=ctx, rcvhwm=1, rcvbuf=2048)   # subscribes, never reads
    col = Collector(d.pub)
    col.start()
    col.ready.wait()
    try:
        d.wait_ready()
        ctl = Control(d.ctl)
        col.wait_for(lambda: any(m.rows[-1, 0] > 6 * 250 for m in col.of("imud/imu0/raw")),
                     60, "6 s of imu0")  # by seq: device time jumps
        yield d, col, ctl, stalled, tmp
    finally:
        col.halt.set()
        col.join(2)
        stalled.close()
        ctx.destroy(0)
        if d.proc.poll() is None:
            d.stop()


def rows(msgs, kind_topic):
    ms = [m for m in msgs if m.topic == kind_topic and not m.last_value]
    return np.concatenate([m.rows for m in ms]) if ms else np.empty((0, 0))


def test_every_message_kind_arrives(live):
    d, col, ctl, *_ = live
    topics = {m.topic for m in col.msgs}
    for dev in ("imu0", "imu1"):
        for kind in ("raw", "orientation", "motion", "status"):
            assert f"imud/{dev}/{kind}" in topics
    assert "imud/_/heartbeat" in topics
    hb = col.of("imud/_/heartbeat")[-1].data
    assert hb["protocol"] == wire.PROTOCOL_VERSION and set(hb["devices"]) == {"imu0", "imu1"}
    segs = col.wait_for(lambda: col.of("imud/imu0/segment"), 10, "a segment report")
    seg = segs[0].data
    assert seg["device"] == "imu0" and set(schema.SEG_COLS) <= set(seg)
    assert seg["t_end"] > seg["t_start"]
    ori = col.of("imud/imu0/orientation")[-1]
    assert ori.columns == wire.COLUMNS[wire.ORIENTATION]
    q = ori.rows[-1, 2:6]
    assert abs(np.linalg.norm(q) - 1) < 1e-6


def test_rows_are_batched_per_block_with_receive_times(live):
    d, col, *_ = live
    for m in col.of("imud/imu1/raw")[:50]:
        assert m.rows.shape[1] == len(wire.COLUMNS[wire.RAW])
        assert m.first_seq == int(m.rows[0, 0])
        assert 0 < m.host_ns_first <= m.host_ns_last <= m.pub_ns <= m.recv_ns
    # the burst of imu1 arrives as a few big blocks, not one message per sample
    assert max(len(m.rows) for m in col.of("imud/imu1/raw")) > 16 // 2


def test_no_loss_for_a_reader_while_another_subscriber_stalls(live):
    d, col, ctl, stalled, _ = live
    raw = rows(col.msgs, "imud/imu0/raw")
    seq = raw[:, 0]
    assert np.all(np.diff(seq) == 1), "imu0 samples lost on the way to a reading subscriber"
    st = ctl.call("status")
    assert st["daemon"]["publisher"]["errors"] == 0
    assert st["devices"]["imu0"]["rate_hz"] > 200  # the core kept pace
    # the stalled one was subscribed all along (the drop path itself: test_publisher.py)
    assert stalled.recv(1000) is not None


def test_nan_burst_is_flagged_and_does_not_poison_state(live):
    d, col, *_ = live
    raw = rows(col.msgs, "imud/imu0/raw")
    nan_rows = np.isnan(raw[:, 2]).sum()
    assert nan_rows == 25
    mot = rows(col.msgs, "imud/imu0/motion")
    flags = mot[:, wire.COLUMNS[wire.MOTION].index("flags")].astype(np.int64)
    assert (flags & schema.FLAG_BAD_VALUE).sum() >= 25
    ori = rows(col.msgs, "imud/imu0/orientation")
    after = ori[ori[:, 0] > raw[np.isnan(raw[:, 2]), 0].max()]
    assert len(after) > 100 and np.isfinite(after[:, 2:9]).all()


def test_time_jump_keeps_publishing(live):
    d, col, *_ = live
    raw = rows(col.msgs, "imud/imu0/raw")
    t = raw[:, 1]
    jump = np.flatnonzero(np.diff(t) > 10)
    assert len(jump) == 1
    ori = rows(col.msgs, "imud/imu0/orientation")
    later = ori[ori[:, 0] > raw[jump[0] + 1, 0]]
    assert len(later) > 100 and np.isfinite(later[:, 2:6]).all()


def test_unplug_publishes_status_and_comes_back(live):
    d, col, *_ = live
    states = [m.data["state"] for m in col.of("imud/imu0/status")]
    assert "disconnected" in states
    back = states[states.index("disconnected"):]
    assert "streaming" in back
    last = col.of("imud/imu0/status")[-1].data
    assert last["reconnects"] >= 1
    assert rows(col.msgs, "imud/imu0/raw")[-1, 1] > 50 + T_UNPLUG + 1  # streaming after it


def test_ring_overrun_is_counted_and_published(live):
    d, col, ctl, *_ = live
    col.wait_for(lambda: [m.data for m in col.of("imud/imu1/status") if m.data["overruns"]],
                 5, "an overrun status")
    st = col.of("imud/imu1/status")[-1].data  # long after the burst: every gap seen
    assert st["overruns"] > 0 and st["seq_gaps"] == st["overruns"]
    raw = rows(col.msgs, "imud/imu1/raw")
    missing = int(raw[-1, 0] - raw[0, 0] + 1 - len(raw))
    now = ctl.call("status", device="imu1")["devices"]["imu1"]
    assert missing == now["overruns"] == now["seq_gaps"]


def test_late_subscriber_gets_last_values_at_once(live):
    d, col, *_ = live
    with Subscriber(d.pub, topics=("imud/imu1/status", "imud/_/heartbeat")) as sub:
        got = {}
        deadline = time.monotonic() + 2
        while len(got) < 2 and time.monotonic() < deadline:
            m = sub.recv(100)
            if m is not None:
                got.setdefault(m.topic, m)
    assert set(got) == {"imud/imu1/status", "imud/_/heartbeat"}
    assert all(m.last_value for m in got.values())


def test_control_commands(live):
    d, col, ctl, _, tmp = live
    assert ctl.call("ping")["protocol"] == wire.PROTOCOL_VERSION
    devs = ctl.call("devices")["devices"]
    assert [x["name"] for x in devs] == ["imu0", "imu1"]
    assert devs[0]["raw_columns"] == wire.COLUMNS[wire.RAW]
    assert ctl.call("set", device="imu0", params={"beta": 0.05})["set"] == ["imu0"]
    assert ctl.call("devices")["devices"][0]["core"]["beta"] == 0.05
    for bad, key in (({"beta": -1.0}, "beta"), ({"no_such_key": 1}, "no_such_key"), ({"beta": "x"}, "beta")):
        with pytest.raises(ImudError, match=key):
            ctl.call("set", params=bad)
    with pytest.raises(ImudError, match="nope"):
        ctl.call("status", device="nope")
    with pytest.raises(ImudError, match="unknown command"):
        ctl.call("fly")
    assert ctl.call("reset", device="imu1")["reset"] == ["imu1"]
    # a malformed request gets an error reply, and the socket still works
    sock = zmq.Context.instance().socket(zmq.REQ)
    sock.connect(d.ctl)
    sock.send(b"\xff not json")
    assert sock.poll(2000) and b'"ok":false' in sock.recv()
    sock.close(0)
    assert ctl.call("ping")["pong"]


def test_bias_capture_at_rest(live):
    d, col, ctl, *_ = live
    ctl.call("bias_capture", device="imu0", seconds=0.4)
    st = col.wait_for(lambda: [m.data for m in col.of("imud/imu0/status")
                               if (m.data.get("bias_capture") or {}).get("state") == "done"],
                      10, "bias capture done")[-1]
    assert np.allclose(st["gyro_bias"], [0.001, -0.002, 0.0005], atol=4e-4)
    with pytest.raises(ImudError, match="seconds"):
        ctl.call("bias_capture", seconds=-1)


def test_record_start_stop_writes_every_raw_sample(live):
    from imud.io.recording import read_recording

    d, col, ctl, _, tmp = live
    path = tmp / "rec.imud"
    ctl.call("record_start", path=str(path))
    with pytest.raises(ImudError, match="already recording"):
        ctl.call("record_start", path=str(path))
    time.sleep(1.0)
    ctl.call("record_stop")
    with pytest.raises(ImudError, match="not recording"):
        ctl.call("record_stop")
    rec = read_recording(path)
    info, blk = rec["imu0"]
    assert len(blk) > 150 and np.all(np.diff(blk.seq) == 1)
    time.sleep(0.2)
    raw = rows(col.msgs, "imud/imu0/raw")
    pub = raw[np.isin(raw[:, 0], blk.seq)]
    assert len(pub) == len(blk)
    np.testing.assert_array_equal(pub[:, 1:], blk.data)  # bit for bit, NaN where NaN


def test_sigterm_stops_within_a_second(live):
    d, *_ = live
    took = d.stop()
    assert d.proc.returncode == 0, d.stderr()
    assert took < 1.0, f"shutdown took {took:.2f} s"
    err = d.stderr()
    assert "Traceback" not in err and "stopping" in err
    assert "device imu0: stopped" in err and "device imu1: stopped" in err  # final status too
