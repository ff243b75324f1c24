"""Both sensors side by side in one daemon (issue 5 part 4), in real time for 60 s:
a fake 1044_0 at 250 Hz (fake_spatial, real-time bus) and the Xsens MTi-G-700
emulator at 100 Hz on a pty (imud.devices.xsens.emulator) through the real
Xsens driver, both playing the same synthetic motion from the same instant.

Checked: both streams complete (every sample published, no sequence gaps),
one monotonic time axis (host-monotonic seconds, next to the receive times),
the motion segments of the two devices start within 20 ms of each other, and
``imud replay`` of the daemon's recording of both gives both devices' segments
exactly as live.
"""

import subprocess
import sys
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
from imud.devices.xsens import emulator

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

DURATION_S = 60.0
TRAJECTORY = "kuka_linear"        # 3 s rest, 1.2 s motion along x, y, z at once, 3 s rest; looped


def xsens_motion_start(emu) -> float:
    """Host time (s) of the emulator's motion index 0, from its packet schedule.

    The emulator streams packet ``i`` of its motion at ``_next_sample - (_motion_index
    - i) * period``; read the pair until it is consistent (its thread updates both).
    """
    period = 1.0 / emu.packet_rate
    for _ in range(1000):
        i1, nxt, i2 = emu._motion_index, emu._next_sample, emu._motion_index
        if i1 == i2:
            return nxt - i1 * period
        time.sleep(0.001)
    raise AssertionError("emulator schedule not readable")


def test_phidgets_and_xsens_in_one_daemon_share_one_time_axis(monkeypatch, tmp_path):
    emu = emulator.XsensEmulator(rate_hz=100, trajectory=TRAJECTORY, seed=2)
    port = emu.start()
    bus = FakeBus(realtime=True)
    # at rest at the motion's first pose until the Xsens schedule is known
    from imud.devices.trajectories import make_trajectory

    xsens_period = len(make_trajectory(TRAJECTORY, 100.0)) / 100.0   # the emulator's loop
    motion = TrajectoryMotion(TRAJECTORY, start_s=time.monotonic() + 1e6, loop=True, seed=3,
                              period_s=xsens_period)
    bus.motion = motion
    monkeypatch.setattr(phidgets, "spatial_factory", bus.factory())
    runner = threading.Thread(target=bus.run, args=(DURATION_S + 30.0,), daemon=True)
    runner.start()

    pub = f"tcp://127.0.0.1:{free_port()}"
    cfg = config_from_dict({
        "devices": [
            {"name": "phidgets", "kind": "phidgets", "attach_timeout_s": 2.0},
            {"name": "mti", "kind": "xsens", "port": port, "baudrate": 115200,
             "output_rate_hz": 100},
        ],
        "daemon": {"pub_endpoint": pub, "ctl_endpoint": f"tcp://127.0.0.1:{free_port()}",
                   "status_period": 0.5, "log_level": "warning",
                   "record_path": str(tmp_path / "both.imudrec")}})
    daemon = Daemon(cfg)
    th = threading.Thread(target=daemon.run, kwargs={"install_signals": False}, daemon=True)
    msgs = {"raw": [], "segment": [], "status": []}
    collecting = threading.Event()
    collecting.set()
    sub = Subscriber(pub, topics=("imud/phidgets/", "imud/mti/"))

    def collect():
        while collecting.is_set():
            m = sub.recv(timeout_ms=100)
            if m is not None and not m.last_value and m.kind in msgs:
                msgs[m.kind].append(m)

    collector = threading.Thread(target=collect, daemon=True)
    collector.start()
    try:
        th.start()
        deadline = time.monotonic() + 120
        while len(daemon.runners) < 2 or not daemon._consumer.is_alive():
            assert th.is_alive(), "daemon died"
            assert time.monotonic() < deadline, "daemon not ready"
            time.sleep(0.05)
        # the same motion on the Phidgets from the instant the Xsens emulator's started
        motion.start_s = xsens_motion_start(emu)
        t_begin = time.monotonic()
        time.sleep(DURATION_S)
        t_end = time.monotonic()
    finally:
        daemon.stopping.set()
        th.join(5)
        time.sleep(0.3)
        collecting.clear()
        if collector.is_alive():
            collector.join(2)
        sub.close()
        emu.stop()

    by = {name: [m for m in msgs["raw"] if m.device == name] for name in ("phidgets", "mti")}
    runners = {r.name: r for r in daemon.runners}
    devs = {r.name: r.dev for r in daemon.runners}
    report = []
    for name, rate in (("phidgets", 250.0), ("mti", 100.0)):
        rows = np.concatenate([m.rows for m in by[name]])
        cols = by[name][0].columns
        seq, t = rows[:, cols.index("seq")], rows[:, cols.index("t")]
        recv_s = np.concatenate([np.full(len(m.rows), m.host_ns_last) for m in by[name]]) / 1e9
        span = t[-1] - t[0]
        report.append(f"{name}: {len(t)} samples over {span:.2f} s = {len(t) / span:.2f} Hz")
        # complete: what arrived is contiguous to the last sample (the first ones went out
        # before the subscription reached the publisher: ZeroMQ's slow joiner), and the daemon
        # published every sample its driver took, without a gap
        assert np.all(np.diff(seq) == 1), f"{name}: sequence gaps after {seq[np.flatnonzero(np.diff(seq) != 1)]}"
        r = runners[name]
        assert r.samples == seq[-1] + 1 and r.seq_gaps == 0
        # (a sample the Xsens driver reads while the daemon shuts down can come after the
        # consumer's last pass: its reader is not always joined within the 0.3 s stop)
        assert 0 <= devs[name].counters["pushed"] - r.samples <= (0 if name == "phidgets" else 1)
        assert np.all(np.diff(t) > 0), f"{name}: time not monotonic"
        assert span > DURATION_S - 1 and len(t) / span == pytest.approx(rate, rel=0.01)
        # sample time vs the host time its block was taken: never later than a few ms (the
        # offset slews towards a better pairing, so t may briefly run a little ahead)
        lag = recv_s - t
        report.append(f"{name}: host receive - t: min {lag.min() * 1e3:+.2f} ms, "
                      f"median {np.median(lag) * 1e3:+.2f} ms")
        # (in the first second a burst read at start-up is worked off at 50 % of Δt)
        first_s = seq < rate
        ahead = np.flatnonzero((lag < -0.005) & ~first_s)
        why = (f"{name}: ahead of host at seq {seq[ahead][:5]} by {lag[ahead][:5]}; "
               f"{devs[name].timebase.counters}; {devs[name].counters}")
        assert len(ahead) == 0 and np.all(lag > -0.05), why
        assert np.median(lag) < 0.05, f"{name}: not on the host axis"
        assert_device_dt(t, 1.0 / rate)                    # Δt from the device's clock
        assert t[0] < t_begin + 1 and t[-1] > t_end - 1     # both on the same monotonic axis

    seg = {name: sorted(m.data["t_start"] for m in msgs["segment"] if m.device == name)
           for name in ("phidgets", "mti")}
    report.append(f"segments: phidgets {len(seg['phidgets'])}, mti {len(seg['mti'])}")
    assert len(seg["mti"]) >= 6 and len(seg["phidgets"]) >= 6
    deltas = []
    for ts in seg["mti"]:
        nearest = min(seg["phidgets"], key=lambda tp: abs(tp - ts))
        deltas.append(nearest - ts)
    deltas = np.array(deltas)
    report.append("segment start phidgets - mti (ms): "
                  + " ".join(f"{d * 1e3:+.1f}" for d in deltas))
    print("\n".join(report))
    assert np.all(np.abs(deltas) < 0.020), report[-1]

    # imud replay of the recording of both gives both devices' results, as live
    out = subprocess.run([sys.executable, "-m", "imud", "replay", str(tmp_path / "both.imudrec"),
                          "-o", str(tmp_path / "both.csv"), "--segments", str(tmp_path / "seg.csv")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    for name in ("phidgets", "mti"):
        table = np.genfromtxt(tmp_path / f"seg.{name}.csv", delimiter=",", names=True)
        replayed = np.sort(np.atleast_1d(table["t_start"]))
        assert len(replayed) == len(seg[name]), f"{name}: replay {replayed}, live {seg[name]}"
        print(f"replay {name}: {len(replayed)} segments, largest |live - replay| "
              f"{np.max(np.abs(np.array(seg[name]) - replayed)) * 1e3:.6f} ms")
        assert np.allclose(seg[name], replayed, rtol=0, atol=1e-6)
