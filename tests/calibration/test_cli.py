"""``imud calibrate`` end to end: recordings in, calibration files out, bad input refused."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
import zmq

from imud.calibration.files import load_calibration, save_calibration
from imud.core.calibration import Calibration
from imud.cli import main
from imud.schema import IN_MAG
from imud.devices.sensor_model import SensorErrors

from .synth import quadrant_attitudes, quiet_errors, recording, six_orientations, write_csv
from .test_files import THESIS

DEG = math.pi / 180


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    out = {}
    errors = quiet_errors(acc_scale=np.array([0.01, -0.006, 0.004]), acc_bias=np.array([0.05, -0.03, 0.08]))
    _, data = recording(six_orientations(), errors, seed=1)
    write_csv(d / "six.csv", data, 250.0)
    out["six"] = d / "six.csv"
    e = SensorErrors.ideal(9.81)
    e.acc_noise, e.gyr_noise = 280e-6 * 9.80665, 0.095 * DEG
    e.offset_params = load_calibration(THESIS).offset_model
    _, data = recording(quadrant_attitudes(6, seed=3), e, seed=3, hold_s=3.0)
    write_csv(d / "quad.csv", data, 250.0)
    out["quad"] = d / "quad.csv"
    _, data = recording(quadrant_attitudes(2, seed=4), e, seed=4, hold_s=3.0)
    write_csv(d / "few.csv", data, 250.0)
    out["few"] = d / "few.csv"
    # a rotation sequence with hard iron: many short holds in random attitudes
    e2 = quiet_errors()
    _, data = recording(quadrant_attitudes(8, seed=5), e2, seed=5, hold_s=0.3, move_s=0.4)
    data[:, IN_MAG] += [15.0, -8.0, 30.0]
    write_csv(d / "rot.csv", data, 250.0)
    out["rot"] = d / "rot.csv"
    # no rest at all: a random walk
    rng = np.random.default_rng(0)
    walk = np.zeros((1500, 10))
    walk[:, 0] = np.arange(1500) / 250.0
    walk[:, 1:4] = [0, 0, 9.81] + np.cumsum(rng.normal(0, 0.05, (1500, 3)), axis=0)
    walk[:, 4:7] = rng.normal(0, 0.2, (1500, 3))
    write_csv(d / "walk.csv", walk, 250.0)
    out["walk"] = d / "walk.csv"
    return out


def run(*argv):
    return main(["calibrate", *map(str, argv)])


def test_gravity_then_offsets_then_gyro_then_mag_build_one_file(files, tmp_path, capsys):
    cal_path = tmp_path / "cal.yaml"
    assert run("gravity", files["six"], "-o", cal_path, "--serial", "370042", "--plot", tmp_path / "g.svg") == 0
    out = capsys.readouterr()
    assert "eq. 4.1" in out.out and "eq. 4.2" in out.out and "core:" in out.err
    assert "+x up" in (tmp_path / "g.svg").read_text() and "six.csv" in (tmp_path / "g.svg").read_text()
    cal = load_calibration(cal_path)
    # the eq. 4.2 mean: |g| scaled by the mean of the axes' scale errors (1 %, -0.6 %, 0.4 %)
    assert cal.serial == "370042" and cal.gravity == pytest.approx(9.81 * (1 + (0.01 - 0.006 + 0.004) / 3), abs=0.002)
    g_test = cal.gravity
    assert set(cal.quality["gravity"]["median_m_s2"]) == {"+x", "-x", "+y", "-y", "+z", "-z"}

    assert run("offsets", files["quad"], "-o", cal_path, "--plot", tmp_path / "off.png") == 0
    out = capsys.readouterr()
    assert "fits better" in out.out and "coverage" in out.out
    assert (tmp_path / "off.png").stat().st_size > 10000
    cal = load_calibration(cal_path)
    assert cal.offset_model is not None and cal.gravity == g_test  # offsets removed the tested |g|
    assert "gravity test" in cal.quality["offsets"]["gravity_from"]
    assert set(cal.quality) == {"gravity", "offsets"} and cal.serial == "370042"

    assert run("gyro-bias", files["six"], "-o", cal_path, "--plot", tmp_path / "gb.png") == 0
    assert run("mag", files["rot"], "-o", cal_path, "--plot", tmp_path / "mag.pdf") == 0
    out = capsys.readouterr()
    assert "hard iron" in out.out
    assert (tmp_path / "gb.png").stat().st_size > 10000 and (tmp_path / "mag.pdf").stat().st_size > 10000
    cal = load_calibration(cal_path)
    np.testing.assert_allclose(cal.gyro_bias, SensorErrors().gyr_bias, atol=2e-4)
    np.testing.assert_allclose(cal.mag_hard_iron, [15.0, -8.0, 30.0], atol=0.5)
    assert cal.offset_model is not None and cal.gravity is not None     # kept
    assert set(cal.quality) == {"gravity", "offsets", "gyro_bias", "mag"}
    assert cal.method.count(";") == 3


def test_offsets_fitted_from_a_recording_predict_its_offsets(files, tmp_path):
    cal_path = tmp_path / "o.yaml"
    assert run("offsets", files["quad"], "-o", cal_path, "--gravity", "9.81") == 0
    q = load_calibration(cal_path).quality["offsets"]
    assert q["n_poses"] == 48 and all(v == 6 for v in q["coverage"].values())
    # the attitude of each pose comes from its own accelerometer (as a filter at rest):
    # the model then describes the offset along gravity; eq. 4.7 stays below the thesis's
    assert max(q["mad_m_s2"].values()) < 0.02


@pytest.mark.parametrize("case,argv,message", [
    ("few", ["offsets", "{few}"], "needs at least 5"),
    ("walk", ["offsets", "{walk}"], "no rest phase"),
    ("walk", ["gravity", "{walk}"], "no rest phase"),
    ("walk", ["gyro-bias", "{walk}"], "no rest phase"),
    ("window", ["offsets", "{six}", "--window", "0.5:3.5", "--window", "3.0:6.0"], "not at rest"),
    ("missing", ["gravity", "{few}"], "missing"),
    ("args", ["offsets"], "one of: an input file, --live"),
    ("badwin", ["offsets", "{six}", "--window", "abc"], "T0:T1"),
    ("badplot", ["gravity", "{six}", "--plot", "g.jpg"], "one of .png, .svg, .pdf"),
])
def test_bad_input_exit_2_and_no_file(files, tmp_path, capsys, case, argv, message):
    cal_path = tmp_path / "never.yaml"
    argv = [a.format(**files) for a in argv]
    assert run(*argv, "-o", cal_path) == 2
    assert message in capsys.readouterr().err
    assert not cal_path.exists()
    assert list(tmp_path.iterdir()) == []


def test_other_sensors_file_is_not_overwritten(files, tmp_path, capsys):
    cal_path = tmp_path / "cal.yaml"
    save_calibration(cal_path, Calibration(serial="111", gyro_bias=np.zeros(3)))
    before = cal_path.read_text()
    assert run("gravity", files["six"], "-o", cal_path, "--serial", "222") == 2
    assert "sensor '111'" in capsys.readouterr().err
    assert cal_path.read_text() == before
    assert run("gravity", files["six"], "-o", cal_path, "--serial", "222", "--replace") == 0
    assert load_calibration(cal_path).gyro_bias is None


def test_broken_existing_file_is_not_overwritten(files, tmp_path, capsys):
    cal_path = tmp_path / "cal.yaml"
    cal_path.write_text("gyro_bias: [oops\n")
    assert run("gyro-bias", files["six"], "-o", cal_path) == 2
    assert "not valid YAML" in capsys.readouterr().err
    assert cal_path.read_text() == "gyro_bias: [oops\n"


# ------------------------------------------------------------------ live, through a PUB socket


def _publisher(data, stop, endpoint_box, speed=10.0, block=25):
    """Publish ``data`` as raw rows of device imu0, looping, ``speed`` x real time."""
    from imud import wire
    from imud.publisher import Publisher

    ctx = zmq.Context.instance()
    pub = Publisher(ctx, "tcp://127.0.0.1:*", 100000, devices=["imu0"])
    endpoint_box.append(pub.endpoint)
    period = data[1, 0] - data[0, 0]
    span = data[-1, 0] - data[0, 0] + period
    seq, loop = 0, 0
    try:
        while not stop.is_set():
            for i in range(0, len(data), block):
                if stop.is_set():
                    break
                rows = data[i:i + block].copy()
                rows[:, 0] += loop * span
                raw = np.column_stack([np.arange(seq, seq + len(rows)), rows])
                pub.rows("imu0", wire.RAW, raw, seq, 0, 0)
                pub.poll_subscriptions()
                seq += len(rows)
                time.sleep(len(rows) * period / speed)
            loop += 1
    finally:
        pub.close()


def test_live_gravity_through_a_daemon_socket(files, tmp_path, capsys):
    from imud.io.readers import read_samples

    data = read_samples(files["six"]).data
    stop, box = threading.Event(), []
    th = threading.Thread(target=_publisher, args=(data, stop, box), daemon=True)
    th.start()
    while not box:
        time.sleep(0.01)
    cal_path = tmp_path / "live.yaml"
    try:
        code = run("gravity", "--live", box[0], "--serial", "live1", "--hold", "2", "-o", cal_path)
    finally:
        stop.set()
        th.join(5)
    err = capsys.readouterr().err
    assert code == 0, err
    assert "+x axis points up" in err and "[####" in err
    cal = load_calibration(cal_path)
    assert cal.serial == "live1"
    med = cal.quality["gravity"]["median_m_s2"]
    assert med["+x"] == pytest.approx(np.hypot(np.hypot(1.01 * 9.81 + 0.05, 0.03), 0.08), abs=0.005)


def test_live_without_daemon_fails_cleanly(tmp_path, capsys):
    cal_path = tmp_path / "x.yaml"
    with zmq.Context.instance().socket(zmq.PUB) as s:
        port = s.bind_to_random_port("tcp://127.0.0.1")
        code = run("gyro-bias", "--live", f"tcp://127.0.0.1:{port}", "--serial", "s",
                   "--timeout", "0.5", "-o", cal_path)
    assert code == 1
    assert "no raw samples" in capsys.readouterr().err
    assert not cal_path.exists()


def test_direct_device_gyro_bias(tmp_path, capsys):
    """The fake device opened directly (no daemon): its gyro bias from the rest before a move."""
    cfg = tmp_path / "fake.yaml"
    cfg.write_text("devices:\n  - name: imu0\n    kind: fake\n    trajectory: kuka_linear\n"
                   "    realtime: false\n    rest_before: 8.0\n    gyr_bias: [0.01, -0.02, 0.005]\n"
                   "    gyr_bias_drift: 0.0\n")
    cal_path = tmp_path / "direct.yaml"
    code = run("gyro-bias", "--direct", cfg, "--hold", "5", "-o", cal_path)
    err = capsys.readouterr().err
    assert code == 0, err
    cal = load_calibration(cal_path)
    assert cal.serial == "FAKE-0"
    np.testing.assert_allclose(cal.gyro_bias, [0.01, -0.02, 0.005], atol=3e-4)


def _live(data, argv, speed=20.0, block=25):
    """``imud calibrate ARGV --live`` against ``data`` published as raw rows; (code, stderr)."""
    stop, box = threading.Event(), []
    th = threading.Thread(target=_publisher, args=(data, stop, box, speed, block), daemon=True)
    th.start()
    while not box:
        time.sleep(0.01)
    try:
        return run(*argv, "--live", box[0], "--serial", "live1")
    finally:
        stop.set()
        th.join(5)


@pytest.mark.parametrize("rate_hz", [250.0, 100.0])
def test_live_hold_is_measured_in_device_time_at_any_rate(tmp_path, capsys, rate_hz):
    """One sample per message, as the daemon sends them (issue 13: at 250 Hz the hold bar
    was full after 2 s and the bias then refused, '2.0 s of rest found, need 5')."""
    e = quiet_errors(gyr_bias=np.array([0.01, -0.02, 0.005]))
    _, data = recording([(0.0, 0.0, 0.0)], e, seed=5, rate_hz=rate_hz, hold_s=12.0)
    cal_path = tmp_path / "bias.yaml"
    code = _live(data, ["gyro-bias", "--hold", "5", "--min-duration", "5", "-o", cal_path], block=1)
    err = capsys.readouterr().err
    assert code == 0, err
    q = load_calibration(cal_path).quality["gyro_bias"]
    assert 5.0 <= q["duration_s"] < 5.0 + 2.0 / rate_hz
    assert q["samples"] == pytest.approx(5.0 * rate_hz, abs=2)
    np.testing.assert_allclose(load_calibration(cal_path).gyro_bias, [0.01, -0.02, 0.005], atol=3e-4)
    assert "5.0/5 s" in err


def test_live_wrong_axis_prompt_updates_in_place(tmp_path, capsys):
    """Held with +z up while +x is asked for: the reason once, on the bar's line, not a
    new line per message (issue 13: 550 lines in 48 s)."""
    z_up, six = (0.0, 0.0, 0.0), six_orientations()
    _, data = recording([z_up, z_up, z_up, z_up] + six, quiet_errors(), seed=6, rate_hz=100.0)
    code = _live(data, ["gravity", "--hold", "2", "-o", tmp_path / "g.yaml"], speed=20.0, block=4)
    err = capsys.readouterr().err
    assert code == 0, err
    first = err.split("+x axis points up")[1].split("-x axis points up")[0]
    assert first.count("that is +z up, not +x: turn the sensor") == 1
    assert first.count("\n") <= 2          # the prompt's end and the bar's


def _turning(rate_dps: float, seconds: float, rate_hz: float = 100.0, mag: bool = True):
    """Samples of a sensor turning about the vertical at a constant rate (with ramps)."""
    from imud.devices.sensor_model import sensor_samples
    from imud.devices.trajectories import Trajectory
    from imud.rotation.arrays import quat_from_axis_angle

    n = int(seconds * rate_hz)
    t = np.arange(n) / rate_hz
    w = np.radians(rate_dps)
    ramp = np.clip(np.minimum(t, t[-1] - t) / 1.0, 0.0, 1.0)     # 1 s up, 1 s down
    yaw = np.cumsum(w * ramp) / rate_hz
    quat = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)
    z = np.zeros((n, 3))
    gyr = np.column_stack([z[:, :2], w * ramp])
    data = sensor_samples(Trajectory("turn", rate_hz, t, z, z.copy(), z.copy(), quat, gyr), quiet_errors(), 7)
    if not mag:
        data[:, IN_MAG] = np.nan
    return data


def test_gyro_bias_leaves_out_a_turn_at_constant_rate(tmp_path, capsys):
    """The demo recording's circle (a constant turn) passed as a rest: +7.66 deg/s of 'bias'
    (issue 13). The magnetometer shows it turning: left out, the real rest gives the bias."""
    from imud.devices.sensor_model import sensor_samples
    from imud.devices.trajectories import make_trajectory

    data = sensor_samples(make_trajectory("demo", 100.0), quiet_errors(), 8)
    write_csv(tmp_path / "demo.csv", data, 100.0)
    cal_path = tmp_path / "cal.yaml"
    assert run("gyro-bias", tmp_path / "demo.csv", "-o", cal_path) == 0
    err = capsys.readouterr().err
    assert "left out" in err and "turned at" in err and "about z" in err
    bias = load_calibration(cal_path).gyro_bias
    np.testing.assert_allclose(bias, quiet_errors().gyr_bias, atol=np.radians(0.01))


@pytest.mark.parametrize("mag", [True, False])
def test_gyro_bias_refuses_a_sensor_that_only_turns(tmp_path, capsys, mag):
    data = _turning(8.0, 20.0, mag=mag)
    write_csv(tmp_path / "turn.csv", data, 100.0)
    cal_path = tmp_path / "cal.yaml"
    assert run("gyro-bias", tmp_path / "turn.csv", "-o", cal_path) == 2
    err = capsys.readouterr().err
    assert "turning in every rest" in err and "8.0" in err
    assert ("magnetic field turned" in err) == mag and ("--max-bias" in err) == (not mag)
    assert not cal_path.exists()
    # a real bias as large is kept when the magnetometer shows the sensor still
    e = quiet_errors(gyr_bias=np.radians([0.0, 0.0, 8.0]))
    _, still = recording([(0.0, 0.0, 0.0)], e, seed=9, rate_hz=100.0, hold_s=10.0)
    write_csv(tmp_path / "still.csv", still, 100.0)
    if mag:
        assert run("gyro-bias", tmp_path / "still.csv", "-o", cal_path) == 0, capsys.readouterr().err
        assert np.degrees(load_calibration(cal_path).gyro_bias[2]) == pytest.approx(8.0, abs=0.01)
