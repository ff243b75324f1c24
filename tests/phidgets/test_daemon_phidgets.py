"""The daemon (in-process) on a fake 1044_0 in simulated time: 60 s at 250 Hz, replug."""

import threading
import time

import numpy as np
import pytest

import imud.devices.phidgets as phidgets
from imud.harness import free_port
from fake_spatial import FakeBus, TrajectoryMotion, assert_device_dt
from imud.client import Subscriber
from imud.config import config_from_dict
from imud.daemon import Daemon

pytestmark = pytest.mark.timeout(240)


class Live:
    """A daemon thread on a fake bus, and a subscriber collecting what it publishes."""

    def __init__(self, bus: FakeBus, monkeypatch):
        monkeypatch.setattr(phidgets, "spatial_factory", bus.factory())
        monkeypatch.setattr(phidgets, "host_clock_ns", bus.now_ns)
        self.bus = bus
        self.pub = f"tcp://127.0.0.1:{free_port()}"
        ctl = f"tcp://127.0.0.1:{free_port()}"
        cfg = config_from_dict({
            "devices": [{"name": "phid", "kind": "phidgets", "attach_timeout_s": 1.0}],
            "daemon": {"pub_endpoint": self.pub, "ctl_endpoint": ctl,
                       "status_period": 0.2, "log_level": "warning"}})
        self.daemon = Daemon(cfg)
        self.thread = threading.Thread(target=self.daemon.run, kwargs={"install_signals": False},
                                       daemon=True)
        self.thread.start()
        deadline = time.monotonic() + 180          # numba compiles the core on first use
        while not self.daemon.runners or self.daemon.control is None or \
                not self.daemon._consumer.is_alive():
            assert self.thread.is_alive(), "daemon died"
            assert time.monotonic() < deadline, "daemon not ready"
            time.sleep(0.05)
        self.dev = self.daemon.runners[0].dev
        self.sub = Subscriber(self.pub, topics=("imud/phid/raw", "imud/phid/status",
                                                "imud/phid/orientation", "imud/phid/segment"))
        self.raw, self.ori, self.status, self.segments = [], [], [], []
        self.collecting = True
        self.collector = threading.Thread(target=self._collect, daemon=True)
        self.collector.start()
        deadline = time.monotonic() + 20           # the subscription has reached the publisher
        while not self.status:                     # once a (periodic) status message arrives
            assert time.monotonic() < deadline, "no status message"
            time.sleep(0.02)

    def _collect(self):
        while self.collecting:
            msg = self.sub.recv(timeout_ms=100)
            if msg is None or msg.last_value:
                continue
            {"raw": self.raw, "orientation": self.ori, "status": self.status,
             "segment": self.segments}[msg.kind].append(msg)

    def run(self, seconds: float, chunk: float = 0.5):
        """Simulated seconds of data, in chunks the consumer drains in between."""
        start = self.bus.now_ns()
        for k in range(1, int(round(seconds / chunk)) + 1):
            self.bus.run_until(start + int(k * chunk * 1e9))
            deadline = time.monotonic() + 10
            while len(self.dev.ring):
                assert time.monotonic() < deadline
                time.sleep(0.002)

    def settle(self, n_raw: int, timeout: float = 10.0):
        deadline = time.monotonic() + timeout
        while sum(len(m.rows) for m in self.raw) < n_raw and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.3)

    def close(self):
        self.daemon.stopping.set()
        self.thread.join(5)
        self.collecting = False
        self.collector.join(2)
        self.sub.close()


@pytest.fixture
def live(monkeypatch):
    lv = Live(FakeBus(), monkeypatch)
    yield lv
    lv.close()


def rows(msgs):
    return np.concatenate([m.rows for m in msgs]), msgs[0].columns


def test_daemon_publishes_60_s_at_250_hz_every_sample_and_no_1e300(live):
    live.run(60.0)
    n = live.bus.delivered
    assert n == 15000
    live.settle(n)
    raw, cols = rows(live.raw)
    seq = raw[:, cols.index("seq")]
    t = raw[:, cols.index("t")]
    assert np.array_equal(seq, np.arange(n))                 # every sample, in order, once
    assert live.sub.lost == 0
    assert len(t) / (t[-1] - t[0] + 0.004) == pytest.approx(250.0, rel=1e-3)
    mag = raw[:, [cols.index(c) for c in ("mag_x", "mag_y", "mag_z")]]
    assert np.isnan(mag).all(axis=1).sum() == n // 2           # the 1e300 samples: NaN
    assert np.nanmax(np.abs(mag)) < 100.0                       # µT, never 1e300 or 1e302
    ori, ocols = rows(live.ori)
    assert len(ori) == n
    q = ori[:, [ocols.index(c) for c in ("qw", "qx", "qy", "qz")]]
    assert np.all(np.isfinite(q))                               # the filter never saw 1e300
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    st = live.status[-1].data
    assert st["state"] == "streaming" and st["seq_gaps"] == 0 and st["overruns"] == 0
    assert st["samples"] == n


def test_daemon_replug_restores_4_ms_status_shows_the_outage_core_continues(live):
    live.run(5.0)
    live.bus.unplug(370001)
    time.sleep(0.5)                                # status published on the state change
    live.bus.run(2.0)
    live.bus.plug(370001)
    live.run(5.0)
    n = live.bus.delivered
    assert n == 2500
    live.settle(n)
    states = [m.data["state"] for m in live.status]
    i = states.index("disconnected")
    assert "streaming" in states[:i] and "streaming" in states[i + 1:]
    last = live.status[-1].data
    assert last["reconnects"] == 1 and last["state"] == "streaming"
    raw, cols = rows(live.raw)
    t = raw[:, cols.index("t")]
    dt = np.diff(t)
    assert len(raw) == n and np.all(dt > 0)
    k = int(np.argmax(dt))
    assert 2.0 < dt[k] < 2.02                      # one step over the outage, its real length
    assert_device_dt(t, 0.004, anchors=(0, k + 1))                # 4 ms again after the replug
    assert last["seq_gaps"] == last["device_gaps"] > 0            # the outage is a counted gap
    ori, ocols = rows(live.ori)
    q = ori[:, [ocols.index(c) for c in ("qw", "qx", "qy", "qz")]]
    assert np.all(np.isfinite(q[-1250:]))                         # the core continued


def test_daemon_finds_the_motion_segment_of_a_synthetic_motion_on_the_host_axis(monkeypatch):
    bus = FakeBus()
    motion = TrajectoryMotion("kuka_linear", start_s=bus.now_ns() / 1e9 + 1.0)
    bus.motion = motion
    lv = Live(bus, monkeypatch)
    try:
        lv.run(1.0 + motion.traj.duration + 1.0)
        lv.settle(bus.delivered)
        (truth,) = motion.traj.segments
        assert len(lv.segments) == 1, [m.data for m in lv.segments]
        seg = lv.segments[0].data
        start_err = seg["t_start"] - (motion.start_s + truth.t_start)
        end_err = seg["t_end"] - (motion.start_s + truth.t_end)
        print(f"segment start {start_err * 1e3:+.1f} ms, end {end_err * 1e3:+.1f} ms from the truth")
        assert -0.05 < start_err < 0.3 and -0.3 < end_err < 0.5
    finally:
        lv.close()
