"""PhidgetsDevice on the fake Spatial (data path) and on the real library (no-device paths)."""

import logging
import math
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from fake_spatial import PUNK_DBL, FakeBus, assert_device_dt
from imud.config import config_from_dict
from imud.schema import IN_ACC, IN_GYR, IN_MAG, IN_T
from imud.devices.base import DISCONNECTED, ERROR, STREAMING, DeviceNotFound
from imud.devices.phidgets import PhidgetsDevice
from imud.errors import ConfigError

G = 9.80665


def make(bus, statuses=None, **keys):
    entry = {"name": "phid", "kind": "phidgets", "attach_timeout_s": 0.5, **keys}
    cfg = config_from_dict({"devices": [entry]}).devices[0]
    statuses = [] if statuses is None else statuses
    dev = PhidgetsDevice(cfg, lambda d, s: statuses.append((s.state, s.message)),
                         spatial_factory=bus.factory(), clock_ns=bus.now_ns)
    return dev, statuses


def opened(**keys):
    """A fake bus and a device on it, opened: (bus, device, its status log)."""
    bus = FakeBus()
    dev, statuses = make(bus, **keys)
    dev.open()
    return bus, dev, statuses


def drain(dev):
    return dev.ring.pop_all()


# ------------------------------------------------------------------ data path

def test_60_s_at_250_hz_every_sample_accounted_and_no_1e300_reaches_the_core():
    bus, dev, statuses = opened()
    assert dev.interval_ms == 4
    bus.run(60.0)
    blk = drain(dev)
    c = dev.counters
    n = bus.delivered
    assert n == 15000                                   # 60 s * 250 Hz
    assert c["samples"] == n == c["pushed"] == len(blk)
    assert c["time_dropped"] == c["gaps"] == c["ring_full"] == 0 and dev.ring.overruns == 0
    assert np.array_equal(blk.seq, np.arange(n))        # contiguous, nothing bridged
    data = blk.data
    assert np.all(np.isfinite(data[:, IN_ACC])) and np.all(np.isfinite(data[:, IN_GYR]))
    mag = data[:, IN_MAG]
    assert not np.any(np.abs(mag[np.isfinite(mag)]) > 1e6)   # no 1e300 (nor 1e302 µT)
    missing = np.isnan(mag).all(axis=1)
    assert missing.sum() == c["mag_missing"] == bus.devices[370001].mag_events_missing == n // 2
    assert np.all(np.isnan(mag[missing])) and np.all(np.isfinite(mag[~missing]))
    t = data[:, IN_T]
    assert_device_dt(t, 0.004)                          # device clock, not USB arrival jitter
    assert 59.9 < t[-1] - t[0] < 60.1
    assert statuses[-1][0] == STREAMING


def test_units_are_converted_at_the_edge():
    def motion(t):
        return (0.1, -0.2, -1.0), (90.0, -45.0, 180.0), (0.5, -0.25, 0.1)

    bus = FakeBus(motion=motion)
    dev, _ = make(bus)
    dev.open()
    bus.run(0.1)
    blk = drain(dev)
    row = blk.data[~np.isnan(blk.data[:, 7])][0]
    assert row[IN_ACC] == pytest.approx([-0.1 * G, 0.2 * G, G])          # +g on the axis up
    assert row[IN_GYR] == pytest.approx([math.pi / 2, -math.pi / 4, math.pi])
    assert row[IN_MAG] == pytest.approx([50.0, -25.0, 10.0])             # gauss -> µT
    info = dev.info()
    assert (info.kind, info.model, info.serial, info.rate_hz) == ("phidgets", "1044_0", "370001", 250.0)
    assert info.units["mag"] == "uT"


def test_acc_sign_plus_one_keeps_the_reported_sign():
    bus, dev, _ = opened(acc_sign=1.0)
    bus.run(0.05)
    assert drain(dev).data[0, 3] == pytest.approx(-G)


def test_8_ms_interval_averages_two_samples_and_always_has_the_field():
    bus, dev, _ = opened(data_interval_ms=8)
    bus.run(2.0)
    blk = drain(dev)
    assert len(blk) == 250 and dev.info().rate_hz == 125.0
    assert np.all(np.isfinite(blk.data[:, IN_MAG]))
    assert_device_dt(blk.data[:, IN_T], 0.008)


def test_replug_restores_4_ms_and_time_stays_monotonic_and_status_shows_the_outage():
    bus, dev, statuses = opened()
    ch = dev._ch
    bus.run(5.0)
    before = drain(dev)
    bus.unplug(370001)
    assert dev.status.state == DISCONNECTED
    bus.run(2.0)                      # nothing attached: no data
    assert len(dev.ring) == 0
    bus.plug(370001)                  # comes back at 8 ms, timestamp from 0
    assert ch.interval_history == [4, 4] and dev.interval_ms == 4
    bus.run(5.0)
    after = drain(dev)
    assert len(after) == 1250                            # 4 ms again, not 8 ms
    t = np.concatenate([before.data[:, IN_T], after.data[:, IN_T]])
    dt = np.diff(t)
    assert np.all(dt > 0)
    gap = after.data[0, IN_T] - before.data[-1, IN_T]
    assert 2.0 < gap < 2.0 + 0.02                         # the real outage, not -5 s, not huge
    assert_device_dt(t, 0.004, anchors=(0, len(before)))   # paired at start and after the replug
    states = [s for s, _ in statuses]
    i = states.index(DISCONNECTED)
    assert STREAMING in states[:i] and STREAMING in states[i:]
    assert dev.status.reconnects == 1 and dev.timebase.counters.restarts == 1
    missed = after.seq[0] - before.seq[-1] - 1
    assert missed == dev.status.gaps and 495 <= missed <= 505   # the outage shows as a seq gap


def test_selects_the_device_by_serial_number():
    bus = FakeBus(serials=(111, 222))
    dev, _ = make(bus, serial=222)
    dev.open()
    assert dev.info().serial == "222"
    assert bus.devices[222].channel is not None and bus.devices[111].channel is None
    other, _ = make(bus, serial=333)
    with pytest.raises(DeviceNotFound) as err:
        other.open()
    msg = str(err.value)
    assert "serial 333" in msg and "0.5 s" in msg and "udev" in msg and "\n" not in msg


def test_zero_gyro_waits_out_the_zero_rates_and_does_not_push_them(caplog):
    def motion(t):
        return (0.0, 0.0, -1.0), (0.5, -0.3, 0.2), (0.2, 0.0, -0.4)   # a small gyro bias

    bus = FakeBus(motion=motion)
    dev, statuses = make(bus, zero_gyro_at_start=True, zero_gyro_wait_s=2.0)
    opened = threading.Event()
    errors = []

    def do_open():
        try:
            dev.open()
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)
        opened.set()

    caplog.set_level(logging.INFO, logger="imud.devices.phidgets")
    th = threading.Thread(target=do_open)
    th.start()
    deadline = time.monotonic() + 5
    while dev._ch is None or dev._ch.zero_calls == 0:     # wait for zeroGyro()
        assert time.monotonic() < deadline
        time.sleep(0.001)
    assert not opened.is_set()                             # open() waits
    while not opened.is_set():
        bus.run(0.1)
        assert time.monotonic() < deadline
    th.join()
    assert not errors
    bus.run(1.0)
    blk = drain(dev)
    skipped = dev.counters["zeroing_skipped"]
    assert 495 <= skipped <= 505                           # 2 s of zero-rate samples
    pushed = blk.data[:, IN_GYR]
    assert not np.any(np.all(pushed == 0.0, axis=1))       # no zero-rate sample reached the ring
    assert dev.counters["samples"] == skipped + dev.counters["pushed"]
    assert any("keep the device still" in r.getMessage() for r in caplog.records)
    assert any("zeroing gyro" in m for _, m in statuses)


def test_mag_correction_is_applied_on_every_attach():
    params = [0.5, 0.01, -0.02, 0.03, 1.1, 0.9, 1.0, 0.0, 0.01, 0.0, -0.01, 0.0, 0.02]
    bus, dev, _ = opened(mag_correction=params)
    ch = dev._ch
    assert ch.mag_correction == params
    ch.mag_correction = None
    bus.unplug(370001)
    bus.plug(370001)
    assert ch.mag_correction == params


def test_mag_correction_needs_13_numbers():
    with pytest.raises(ConfigError, match="mag_correction: expected 13"):
        make(FakeBus(), mag_correction=[1.0, 2.0])


def test_error_event_is_reported_and_streaming_goes_on():
    bus, dev, statuses = opened()
    dev._ch.fire_error(4099, "One or more packets were lost")
    assert dev.status.state == STREAMING and "packets were lost" in dev.status.message
    bus.run(0.1)
    assert len(drain(dev)) == 25


def test_stall_while_attached_sets_error_status():
    bus, dev, _ = opened(stall_timeout_s=0.2)
    bus.run(0.1)
    dev.start()
    try:
        bus.clock.advance_to(bus.clock.ns + 1_000_000_000)   # 1 s, no data
        deadline = time.monotonic() + 3
        while dev.status.state != ERROR:
            assert time.monotonic() < deadline
            time.sleep(0.02)
        assert "no data" in dev.status.message
        bus.run(0.1)                                           # data again
        assert dev.status.state == STREAMING
    finally:
        dev.stop()
        dev.close()


def test_nothing_is_pushed_after_stop():
    bus, dev, _ = opened()
    dev.start()
    bus.run(0.1)
    dev.stop()
    n = len(dev.ring)
    bus.run(0.1)
    assert len(dev.ring) == n
    dev.close()
    assert bus.devices[370001].channel is None


def test_usb_stalls_bunch_arrivals_but_not_sample_times():
    bus = FakeBus(stall_every_s=1.0, stall_s=0.05)   # host busy 50 ms once a second
    dev, _ = make(bus)
    dev.open()
    bus.run(10.0)
    blk = drain(dev)
    assert len(blk) == 2500
    assert_device_dt(blk.data[:, IN_T], 0.004)
    assert np.ptp(np.diff(blk.host_ns)) > 40e6            # the arrivals did bunch


# ------------------------------------------------------- no-device paths, real library

def _real_library_loads() -> bool:
    try:
        from Phidget22.Devices.Spatial import Spatial
        Spatial()
        return True
    except Exception:
        return False


def real_cfg(**keys):
    entry = {"name": "phid", "kind": "phidgets", "attach_timeout_s": 0.3, **keys}
    return config_from_dict({"devices": [entry]}).devices[0]


def test_module_import_does_not_need_phidget22():
    code = ("import sys; sys.modules['Phidget22'] = None\n"
            "import imud.devices.phidgets as p\n"
            "from imud.config import config_from_dict\n"
            "cfg = config_from_dict({'devices': [{'kind': 'phidgets'}]}).devices[0]\n"
            "dev = p.PhidgetsDevice(cfg)\n"
            "try:\n    dev.open()\nexcept p.DeviceNotFound as e:\n    print('NOTFOUND', e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "NOTFOUND" in out.stdout and "pip install phidget22" in out.stdout


def test_real_library_without_a_device_raises_one_clear_line():
    pytest.importorskip("Phidget22")
    dev = PhidgetsDevice(real_cfg(serial=424242))
    t0 = time.monotonic()
    with pytest.raises(DeviceNotFound) as err:
        dev.open()
    msg = str(err.value)
    assert "\n" not in msg
    if _real_library_loads():
        assert time.monotonic() - t0 < 5
        assert "no PhidgetSpatial serial 424242 attached within 0.3 s" in msg
        assert "99-imud.rules" in msg and "USB cable" in msg and "libusb-1.0-0" in msg
    else:
        assert "libusb-1.0-0" in msg and "cannot load libphidget22" in msg


def test_imud_run_without_a_device_exits_1_with_one_line(tmp_path):
    pytest.importorskip("Phidget22")
    cfg = tmp_path / "phidgets.yaml"
    cfg.write_text("devices:\n  - name: phidgets\n    kind: phidgets\n    attach_timeout_s: 0.3\n"
                   "daemon:\n  pub_endpoint: tcp://127.0.0.1:0\n  ctl_endpoint: tcp://127.0.0.1:0\n")
    out = subprocess.run([sys.executable, "-m", "imud", "run", "-c", str(cfg)],
                         capture_output=True, text=True, timeout=120)
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert out.returncode == 1, out.stderr
    assert "Traceback" not in out.stderr
    errors = [ln for ln in lines if "PhidgetSpatial" in ln or "libphidget22" in ln]
    assert len(errors) == 1, out.stderr
    assert "udev" in errors[0] or "libusb" in errors[0]


def test_shipped_config_loads():
    from imud.config import load_config
    from conftest import REPO
    cfg = load_config(REPO / "config" / "phidgets.yaml")
    (dc,) = cfg.devices
    assert (dc.kind, dc.data_interval_ms, dc.rate_hz, dc.serial) == ("phidgets", 4, 250.0, -1)


def test_bad_events_never_escape_the_handlers_and_are_counted():
    bus, dev, _ = opened()
    ch = dev._ch
    ch._fire("data", [0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 4.0)       # 2 axes
    ch._fire("data", [0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], PUNK_DBL)  # no time
    ch._fire("data", [PUNK_DBL] * 3, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 8.0)   # unknown acc
    c = dev.counters
    assert c["bad_events"] == 1 and c["time_dropped"] == 1 and c["unknown_values"] == 1
    blk = drain(dev)
    assert len(blk) == 1 and np.all(np.isnan(blk.data[0, IN_ACC]))   # NaN: the core skips it
    assert dev.status.dropped == 2
    bus.run(0.1)
    assert len(drain(dev)) == 23   # the stream goes on; its first 2 repeat times 4, 8 ms: dropped
    assert c["samples"] == c["pushed"] + c["time_dropped"] + c["bad_events"] == 28


def test_failed_configuration_after_a_replug_is_an_error_and_data_still_counts():
    from fake_spatial import EPHIDGET_INVALIDARG, FakePhidgetException

    bus, dev, statuses = opened()
    ch = dev._ch
    bus.run(1.0)
    drain(dev)

    def refuse(interval):
        raise FakePhidgetException(EPHIDGET_INVALIDARG, "refused")

    ch.setDataInterval = refuse
    bus.unplug(370001)
    bus.plug(370001)
    assert dev.status.state == ERROR and "configuring after attach failed" in dev.status.message
    assert dev.interval_ms == 8
    bus.run(1.0)
    blk = drain(dev)
    assert len(blk) == 125                                  # the device's 8 ms
    assert np.all(np.diff(blk.seq) == 1) and dev.status.state == ERROR


def test_close_is_not_reported_as_an_outage():
    bus, dev, statuses = opened()
    dev.start()
    dev.stop()
    dev.close()
    assert statuses[-1][0] == "stopped" and dev.counters["detaches"] == 0


LIBUSB_MISSING = """
import ctypes, sys
real = ctypes.cdll.LoadLibrary
def load(name, *a, **k):
    if "phidget22" in str(name):
        raise OSError("libusb-1.0.so.0: cannot open shared object file: No such file or directory")
    return real(name, *a, **k)
ctypes.cdll.LoadLibrary = load
from imud.cli import main
sys.exit(main(["run", "-c", sys.argv[1]]))
"""


def test_library_that_cannot_load_gives_one_line_naming_libusb(tmp_path):
    pytest.importorskip("Phidget22")
    cfg = tmp_path / "phidgets.yaml"
    cfg.write_text("devices:\n  - name: phidgets\n    kind: phidgets\n    attach_timeout_s: 0.3\n"
                   "daemon:\n  pub_endpoint: tcp://127.0.0.1:0\n  ctl_endpoint: tcp://127.0.0.1:0\n")
    out = subprocess.run([sys.executable, "-c", LIBUSB_MISSING, str(cfg)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 1, out.stderr
    assert "Traceback" not in out.stderr
    (line,) = [ln for ln in out.stderr.splitlines() if "libphidget22" in ln]
    assert "cannot load libphidget22" in line and "sudo apt-get install libusb-1.0-0" in line
