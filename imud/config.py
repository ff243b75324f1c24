"""Every configuration key of imud, its type, unit and default, in one place.

A configuration file is YAML with these top-level sections::

    preset: default        # or "thesis": the thesis's choices for the core
    core: {...}            # CoreParams (imud/core/params.py): the numerical pipeline
    devices: [{...}, ...]  # one entry per sensor; ``kind`` picks the class
    daemon: {...}          # DaemonConfig: sockets, recording, logging

Each setting is a dataclass field declared with imud.settings.setting, which
keeps its unit and a one-line description beside the default (docs/config.md
is generated from these). Loading validates every key (imud.settings.build):
an unknown key, a value of the wrong type or outside its range raises
:class:`ConfigError` naming the file, the key path and the bad value.

A file is read as a bounded, regular, UTF-8 text file and parsed by a strict
YAML loader (:func:`load_yaml`): no anchors or aliases (a "billion laughs"
document is refused before it expands), no duplicate keys (a second
``devices:`` would silently replace the first), no nesting deeper than
``MAX_DEPTH``. There are no built-in devices: a device runs only because a
configuration names it, ``kind`` and all.
"""

from __future__ import annotations

import math
import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from yaml.composer import ComposerError
from yaml.constructor import ConstructorError
from yaml.nodes import MappingNode

from imud.core.params import CORE_PRESETS, CoreParams
from imud.errors import ConfigError
from imud.security import endpoint_problem
from imud.settings import brief, build, replace_validated, setting

MAX_FILE_BYTES = 1 << 20    # a configuration or calibration file is text of a few kB
MAX_DEPTH = 32              # nesting of YAML collections
MAX_DEVICES = 64
NAME_MAX = 32               # characters of a device name (it is part of every topic)
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")

# --------------------------------------------------------------------------
# devices: one entry per sensor. Each kind has its own class; ``kind`` picks it.


@dataclass
class DeviceConfig:
    """Keys every device entry has."""

    name: str = setting("imu0", f"device name, used in topics and logs: letters, digits, "
                        f"'_', '.', '-', at most {NAME_MAX} characters")
    kind: str = setting("", "driver: fake (simulated), playback (simulated: a file played "
                        "back), phidgets or xsens; required")
    rate_hz: float = setting(250.0, "nominal sample rate", "Hz", lo=1.0, hi=10000.0)
    ring_capacity: int = setting(65536, "samples the device's ring holds", "samples", lo=16,
                                 hi=1 << 21)
    core: dict = setting(None, "per-device overrides of the core section (same keys)",
                         factory=dict)

    def __post_init__(self):
        problem = name_problem(self.name)
        if problem:
            raise ConfigError(f"name: {brief(self.name)} {problem}")


def name_problem(name: str) -> str | None:
    """Why ``name`` cannot be a device name (it goes into topics, logs and file names), or None."""
    if not isinstance(name, str) or not NAME_RE.fullmatch(name) or len(name) > NAME_MAX:
        return (f"must be 1 to {NAME_MAX} letters, digits, '_', '.', '-', starting with a "
                "letter or digit (it is part of the topics)")
    return None


_FAKE_TRAJECTORIES = ("demo", "kuka_linear", "kuka_linear_slow", "kuka_semicircle",
                      "kuka_semicircle_half", "kuka_arc_30", "kuka_arc_50", "kuka_arc_75",
                      "volksbot_straight_slow", "volksbot_straight_fast", "volksbot_curve",
                      "volksbot_circle", "kuka_offset_semicircle")  # imud.devices.trajectories (a test pins it)


_DEG, _G0 = math.pi / 180.0, 9.80665
# The fake device's sensor models: error settings applied before the entry's own keys
# (``sensor: NAME``). "1044_0" is FakeDeviceConfig's own defaults (the PhidgetSpatial
# Precision 3/3/3 1044_0, imud/devices/sensor_model.py gives the sources). Noise
# densities become a per-sample sigma over the Nyquist band (density sqrt(rate / 2));
# a bias stability b becomes a random walk of density b / 10 per sqrt(s) (it reaches
# b after 100 s, the rule the 1044_0 figures follow).
FAKE_SENSOR_MODELS: dict[str, dict[str, Any]] = {
    "1044_0": {},
    # Xsens MTi-G-700 (MTi 100-series, 4th generation), MTi User Manual MT0605P rev. E
    # (2014) sec. 4.6: gyro full range 450 deg/s, in-run bias stability 10 deg/h, noise
    # density 0.01 deg/s/sqrt(Hz); accelerometer full range 200 m/s^2, in-run bias
    # stability 40 ug, noise density 80 ug/sqrt(Hz); magnetometer noise 0.5 mG. The
    # current 100-series datasheet (MTi-300, Movella 2023) has the same gyro figures and
    # 60 ug/sqrt(Hz), 15 ug for the later accelerometer. Cross-check: Xsens's knowledge
    # base ("RMS noise of accelerometers and gyroscopes") measured 0.0068 m/s^2 at
    # 100 Hz on an MTi at rest, against 80 ug sqrt(50 Hz) = 0.0055 m/s^2 here. Bias and
    # scale: a factory-calibrated unit, chosen a tenth of the 1044_0's (not on the
    # datasheet). Ringing: the thesis measured it on the 1044_0 only (Fig. 4.5); the
    # MTi integrates its 2 kHz samples to the output rate (strapdown integration, same
    # knowledge-base article, whose 400 Hz tap test shows damped vibration the 100 Hz
    # output mostly filters out), so the same mount rings less in its readings.
    "mti_g_700": {
        "rate_hz": 100.0,
        "acc_noise": 80e-6 * _G0 * math.sqrt(50.0), "gyr_noise": 0.01 * _DEG * math.sqrt(50.0),
        "mag_noise": 0.05, "acc_bias_drift": 40e-6 * _G0 / 10.0,
        "gyr_bias_drift": 10.0 / 3600.0 * _DEG / 10.0,
        "acc_bias": [0.002, -0.0015, 0.003], "gyr_bias": [5.2e-05, -3.5e-05, 4.4e-05],
        "acc_scale": [0.0002, -0.00015, 0.0001], "gyr_scale": [-0.0001, 0.00015, 0.0001],
        "acc_range": 200.0, "gyr_range": 450.0 * _DEG,
        "ringing_hz": 0.0,
    },
}
# Ringing of a 1044_0 on the KUKA after a sharp stop (sec. 4.1.2, Fig. 4.5): decays to
# nothing by 0.6 s; the thesis gives no frequency, 8 Hz is chosen (a few periods fit
# in 0.6 s, as "periodisch" implies). Used by ``sensor: 1044_0_kuka``.
FAKE_SENSOR_MODELS["1044_0_kuka"] = {"ringing_hz": 8.0, "ringing_decay_s": 0.6}


@dataclass
class FakeDeviceConfig(DeviceConfig):
    """The built-in synthetic device (imud/devices/fake.py).

    Plays a ground-truth trajectory through the sensor error model
    (imud/devices/sensor_model.py). Error defaults are the PhidgetSpatial 1044_0
    datasheet figures; ``sensor`` picks another model (FAKE_SENSOR_MODELS),
    whose values apply before the entry's own keys. Fault times count from the
    start of streaming (s of played device time); a negative time disables the fault.
    """

    sensor: str = setting("1044_0", "sensor model whose error figures are the defaults of the "
                          "keys below: 1044_0 (PhidgetSpatial, 250 Hz), 1044_0_kuka (the same "
                          "with the ringing after a stop of Fig. 4.5), mti_g_700 (Xsens, "
                          "100 Hz); sources in imud/config.py",
                          choices=tuple(FAKE_SENSOR_MODELS))
    trajectory: str = setting("demo", "synthetic motion to play", choices=_FAKE_TRAJECTORIES)
    realtime: bool = setting(True, "pace samples by the clock; false: as fast as possible (tests)")
    loop: bool = setting(True, "start the trajectory again when it ends; false: play it once")
    seed: int = setting(0, "random seed of the sensor errors (serial number FAKE-<seed>)", lo=0)
    rest_before: float = setting(3.0, "rest before the motion", "s", lo=0.0, hi=3600.0)
    rest_after: float = setting(3.0, "rest after the motion (and between demo motions)", "s",
                                lo=0.0, hi=3600.0)
    wait_when_full: bool = setting(True, "fast mode only: wait for ring space instead of dropping")
    clock: str = setting("auto", "t column: device = the fake's own clock, host = mapped onto host "
                         "monotonic time like real drivers; auto = host in real time, else device",
                         choices=("auto", "device", "host"))
    acc_noise: float = setting(0.002746, "accelerometer white noise sigma per sample "
                               "(1044_0: 280 ug)", "m/s^2", lo=0.0)
    gyr_noise: float = setting(0.001658, "gyroscope white noise sigma per sample "
                               "(1044_0: 0.095 deg/s)", "rad/s", lo=0.0)
    mag_noise: float = setting(0.3, "magnetometer noise sigma per sample (1044_0: 3 mG)", "uT",
                               lo=0.0)
    acc_bias: list[float] = setting(None, "accelerometer bias x, y, z", "m/s^2",
                                    factory=lambda: [0.02, -0.015, 0.03])
    gyr_bias: list[float] = setting(None, "gyroscope bias x, y, z", "rad/s",
                                    factory=lambda: [0.000524, -0.000349, 0.000436])
    acc_bias_drift: float = setting(3.98e-5, "accelerometer bias random walk", "m/s^2/sqrt(s)",
                                    lo=0.0)
    gyr_bias_drift: float = setting(7.33e-6, "gyroscope bias random walk", "rad/s/sqrt(s)", lo=0.0)
    acc_scale: list[float] = setting(None, "accelerometer scale error x, y, z (0.002 = +0.2 %)",
                                     factory=lambda: [0.002, -0.0015, 0.001])
    gyr_scale: list[float] = setting(None, "gyroscope scale error x, y, z",
                                     factory=lambda: [-0.001, 0.0015, 0.001])
    mount_rpy: list[float] = setting(None, "sensor mounted on the moving body at these ZYX roll, "
                                     "pitch, yaw (0, 0, 0: sensor axes = body axes, z up)", "rad",
                                     factory=lambda: [0.0, 0.0, 0.0])
    orientation_offset: bool = setting(False, "add the thesis's orientation-dependent "
                                       "accelerometer offsets (sec. 4.1.2, Tables 4.4-4.6)")
    gravity: float = setting(9.81, "local gravity magnitude", "m/s^2", lo=9.7, hi=9.9)
    acc_range: float = setting(78.5, "accelerometer full scale: readings clip here (1044_0: "
                               "8 g)", "m/s^2", lo=1.0)
    gyr_range: float = setting(34.9, "gyroscope full scale (1044_0: 2000 deg/s)", "rad/s", lo=0.1)
    ringing_hz: float = setting(0.0, "accelerometer ringing after a stop (sec. 4.1.2, Fig. 4.5): "
                                "natural frequency; 0 = none", "Hz", lo=0.0, hi=1000.0)
    ringing_decay_s: float = setting(0.6, "time until the ringing is down to 5 % (Fig. 4.5: "
                                     "0.6 s)", "s", lo=0.01, hi=60.0)
    nan_burst_at: float = setting(-1.0, "fault: NaN samples from this time", "s")
    nan_burst_samples: int = setting(25, "fault: length of the NaN burst", "samples", lo=1)
    disconnect_at: float = setting(-1.0, "fault: unplug at this time", "s")
    disconnect_for: float = setting(2.0, "fault: stay unplugged this long", "s", lo=0.0, hi=3600.0)
    time_jump_at: float = setting(-1.0, "fault: device clock jumps at this time", "s")
    time_jump_by: float = setting(1.0, "fault: size of the clock jump", "s")
    stall_at: float = setting(-1.0, "fault: hold samples back from this time, then deliver the "
                              "backlog at once (overruns a small ring)", "s")
    stall_for: float = setting(1.0, "fault: length of the stall", "s", lo=0.0, hi=3600.0)
    reconnect_backoff_max: float = setting(2.0, "longest wait between reconnection attempts", "s",
                                           lo=0.01, hi=60.0)
    # Magnetic disturbances (imud/devices/sensor_model.py, MagDisturbance): the measured field
    # only, never the truth. Times on the trajectory's clock, so a looping device meets them
    # on every pass, like a magnet at one place on the path.
    mag_magnet_at: float = setting(-1.0, "magnetic disturbance: a magnet starts coming near at "
                                   "this time of the trajectory; negative: none", "s")
    mag_magnet_for: float = setting(5.0, "magnet: time at full strength", "s", lo=0.0, hi=3600.0)
    mag_magnet_ramp: float = setting(0.5, "magnet: time to bring it near, and again to take it "
                                     "away (raised cosine)", "s", lo=0.01, hi=60.0)
    mag_magnet_ut: float = setting(50.0, "magnet: field it adds at full strength (the earth "
                                   "field is about 49 uT; a small magnet a few cm away adds mT)",
                                   "uT", lo=0.0, hi=10000.0)
    mag_magnet_dir: list[float] = setting(None, "magnet: direction x, y, z of the field it adds "
                                          "(any non-zero length), in mag_magnet_frame",
                                          factory=lambda: [1.0, 0.0, 0.0])
    mag_magnet_frame: str = setting("earth", "magnet: earth = fixed in the world (a magnet held "
                                    "beside a sensor that turns in place: a consistent wrong "
                                    "field), sensor = carried on the rig (a hard-iron offset "
                                    "turning with the sensor)", choices=("earth", "sensor"))
    mag_turn_at: float = setting(-1.0, "magnetic disturbance: the field's heading starts turning "
                                 "about the vertical at this time of the trajectory (out and "
                                 "back, as along a steel structure); negative: none", "s")
    mag_turn_deg: float = setting(30.0, "field turn: largest turn, reached halfway (ENU: "
                                  "counter-clockwise > 0)", "deg", lo=-180.0, hi=180.0)
    mag_turn_for: float = setting(40.0, "field turn: duration, out and back (1 - cos profile)",
                                  "s", lo=0.1, hi=3600.0)


@dataclass
class PlaybackConfig(DeviceConfig):
    """Plays a recording file as if it were a device (imud/devices/playback.py).

    ``rate_hz`` is taken from the file when it states one.
    """

    path: str = setting("", "recording (or CSV/HDF5 input) to play")
    source_device: str = setting("", "device in a multi-device recording; empty = the only one")
    realtime: bool = setting(True, "play at the recorded pace; false: as fast as possible")
    loop: bool = setting(False, "start again at the end")
    wait_when_full: bool = setting(True, "fast mode only: wait for ring space instead of dropping")


@dataclass
class PhidgetsConfig(DeviceConfig):
    """PhidgetSpatial 1044_0 through libphidget22 (imud/devices/phidgets.py, docs/phidgets.md).

    ``rate_hz`` is derived from ``data_interval_ms`` (1000 / interval).
    """

    serial: int = setting(-1, "device serial number to open; -1 = the first PhidgetSpatial found",
                          lo=-1)
    data_interval_ms: int = setting(4, "SpatialData interval, re-applied on every attach "
                                    "(the device resets to 8 ms after a replug)", "ms",
                                    lo=1, hi=1000)
    attach_timeout_s: float = setting(5.0, "how long open() waits for the device to attach", "s",
                                      lo=0.1, hi=600.0)
    zero_gyro_at_start: bool = setting(False, "zero the gyroscope when the daemon starts "
                                       "(the device must be still)")
    zero_gyro_wait_s: float = setting(2.0, "time the device reports zero rates while zeroing "
                                      "(libphidget22: 2 s); its samples are not pushed", "s",
                                      lo=0.0, hi=10.0)
    mag_correction: list[float] = setting(
        None, "setMagnetometerCorrectionParameters, 13 numbers from the Phidget Control Panel "
        "compass calibration: [field, offset0..2, gain0..2, T0..T5] (gauss); [] = keep the device's",
        factory=list)
    stall_timeout_s: float = setting(1.0, "attached but no sample for this long: status error", "s",
                                     lo=0.05, hi=60.0)
    acc_sign: float = setting(-1.0, "factor on the reported acceleration so that the axis pointing "
                              "up reads +g (specific force): -1 for the 1044 as the ROS driver "
                              "does; 1 if your unit already reads +1 g up", lo=-1.0, hi=1.0)

    def __post_init__(self):
        super().__post_init__()
        self.rate_hz = 1000.0 / self.data_interval_ms


XSENS_OUTPUTS = ("PacketCounter", "SampleTimeFine", "StatusWord", "Acceleration", "RateOfTurn",
                 "MagneticField", "Quaternion", "EulerAngles", "RotationMatrix", "FreeAcceleration",
                 "DeltaV", "DeltaQ", "Temperature", "UtcTime", "StatusByte", "BaroPressure",
                 "LatLon", "AltitudeEllipsoid", "PositionEcef", "VelocityXYZ", "GnssPvtData")


@dataclass
class XsensConfig(DeviceConfig):
    """Xsens MTi-G-700 over its serial port, MT binary protocol (imud/devices/xsens, docs/xsens.md).

    ``rate_hz`` is ``output_rate_hz``. The driver always adds PacketCounter
    and SampleTimeFine (gap detection, device time) to ``outputs``.
    """

    port: str = setting("/dev/ttyUSB0", "serial port (a udev symlink such as /dev/xsens0 keeps "
                        "it stable across replugs) or a pyserial URL: spy://PORT?file=F logs the "
                        "traffic as hex, socket://HOST:PORT reaches a ser2net port")
    baudrate: int = setting(0, "baud rate; 0 = find it, trying 115200, 2000000, 921600, 460800, "
                            "230400, 57600, 38400, 19200, 9600 as the Xsens tools do", "bit/s",
                            lo=0, hi=4000000)
    output_rate_hz: int = setting(100, "output rate of the sensor items (must divide 400)", "Hz",
                                  lo=1, hi=400)
    outputs: list[str] = setting(None, "MTData2 items the device is configured to send",
                                 factory=lambda: ["PacketCounter", "SampleTimeFine", "StatusWord",
                                                  "Acceleration", "RateOfTurn", "MagneticField",
                                                  "Quaternion"])
    precision: str = setting("float32", "number format of the floating-point items",
                             choices=("float32", "fp1220", "fp1632", "float64"))
    configure: bool = setting(True, "write the output configuration; false: keep the one stored "
                              "in the device (it must hold PacketCounter, SampleTimeFine, "
                              "Acceleration and RateOfTurn)")
    ack_timeout_s: float = setting(0.5, "wait for the reply to one request", "s", lo=0.01, hi=60.0)
    reset_timeout_s: float = setting(3.0, "wait for the device after a Reset or power-up (a real "
                                     "MTi-G-700 can take well over 1 s)", "s", lo=0.1, hi=60.0)
    retries: int = setting(5, "attempts per request before giving up", lo=1, hi=100)
    stall_timeout_s: float = setting(1.0, "no data for this long while measuring: reconnect", "s",
                                     lo=0.05, hi=60.0)
    reconnect_backoff_max: float = setting(5.0, "longest wait between reconnection attempts", "s",
                                           lo=0.01, hi=60.0)

    def __post_init__(self):
        super().__post_init__()
        if 400 % self.output_rate_hz:
            raise ConfigError(f"output_rate_hz: {self.output_rate_hz} must divide 400 "
                              "(e.g. 400, 200, 100, 50)")
        bad = [o for o in self.outputs if o not in XSENS_OUTPUTS]
        if bad:
            raise ConfigError(f"outputs: unknown item(s) {brief(bad)} "
                              f"(known: {', '.join(XSENS_OUTPUTS)})")
        self.rate_hz = float(self.output_rate_hz)


@dataclass(frozen=True)
class DeviceKind:
    """One kind of device: the settings of its entries and the driver that runs it."""

    config: type[DeviceConfig]
    # "module:Class", imported only when a device of this kind is made
    # (imud.devices.make_device): a missing vendor library then matters only
    # to the configurations that use it, and loading a configuration stays light.
    driver: str


# The one registry of device kinds: ``kind`` in a device entry picks one.
DEVICE_KINDS: dict[str, DeviceKind] = {
    "phidgets": DeviceKind(PhidgetsConfig, "imud.devices.phidgets:PhidgetsDevice"),
    "fake": DeviceKind(FakeDeviceConfig, "imud.devices.fake:FakeDevice"),
    "playback": DeviceKind(PlaybackConfig, "imud.devices.playback:PlaybackDevice"),
    "xsens": DeviceKind(XsensConfig, "imud.devices.xsens.driver:XsensDevice"),
}


# --------------------------------------------------------------------------
# daemon: sockets, recording, logging (imud/daemon/).


@dataclass
class DaemonConfig:
    """Keys of the running daemon."""

    pub_endpoint: str = setting("tcp://0.0.0.0:5555", "ZeroMQ PUB endpoint the state is published on")
    ctl_endpoint: str = setting("tcp://127.0.0.1:5556", "ZeroMQ REP control endpoint; "
                                "a non-loopback address requires CURVE keys")
    sndhwm: int = setting(10000, "PUB high-water mark per subscriber; beyond it messages to "
                          "that subscriber are dropped, never waited for", "messages", lo=1,
                          hi=1_000_000)
    heartbeat_period: float = setting(1.0, "period of the heartbeat message", "s", lo=0.05, hi=60.0)
    status_period: float = setting(1.0, "period of device status messages (also sent on every "
                                   "state change)", "s", lo=0.05, hi=60.0)
    curve_server_key: str = setting("", "server key pair for CURVE (DIR/server.key_secret "
                                    "from `imud keys DIR`); empty: no CURVE")
    curve_authorized_dir: str = setting("", "directory of client public keys the server accepts "
                                        "(DIR/authorized from `imud keys DIR`)")
    curve_data: bool = setting(False, "protect the PUB socket with CURVE too (needs the keys above)")
    pub_gate: bool = setting(True, "on a tcp:// pub_endpoint without curve_data, peers connect "
                             "through the gate (imud/gate.py), which lets only the subscriptions "
                             "a subscriber needs reach the XPUB (docs/protocol.md, \"Limits\"); "
                             "false: the XPUB listens itself (a trusted network; ~0.5 % of a "
                             "core less at 350 samples/s)")
    bias_capture_time: float = setting(2.0, "rest time averaged by the bias_capture command", "s",
                                       lo=0.1, hi=600.0)
    bias_capture_timeout: float = setting(60.0, "give up a bias capture if no rest phase that long "
                                          "came within this time", "s", lo=1.0, hi=3600.0)
    record_path: str = setting("", "record every raw sample to this file from start; empty: "
                               "only on the record_start command")
    log_level: str = setting("info", "logging threshold",
                             choices=("debug", "info", "warning", "error"))
    batch_period: float = setting(0.0, "shortest time between two passes of the consumer: "
                                  "0 handles each sample as it comes (lowest latency); e.g. "
                                  "0.01 batches ~10 ms of samples per pass (less CPU, more "
                                  "latency)", "s", lo=0.0, hi=1.0)
    cpu: int | None = setting(-1, "CPU all of the daemon's threads run on: a CPU number, -1 for "
                              "the last one it may use, null to let the scheduler move them. "
                              "On one CPU each hand-off (driver, consumer, ZeroMQ I/O) wakes a "
                              "thread on the running core; across cores a wake can wait for "
                              "the other core to be scheduled (ms on a VM)", lo=-1, hi=4095)

    def __post_init__(self):
        for key in ("pub_endpoint", "ctl_endpoint"):
            problem = endpoint_problem(getattr(self, key))
            if problem:
                raise ConfigError(f"{key}: {brief(getattr(self, key))}: {problem}")


# --------------------------------------------------------------------------


@dataclass
class Config:
    """A whole configuration file."""

    preset: str = setting("default", "core preset applied before the core section",
                          choices=tuple(CORE_PRESETS))
    core: CoreParams = setting(None, "the numerical core", factory=CoreParams)
    devices: list = setting(None, "sensors (none built in: `imud run` needs at least one)",
                            factory=list)
    daemon: DaemonConfig = setting(None, "the daemon", factory=DaemonConfig)
    source: str = field(default="<defaults>", metadata={"internal": True})

    def device_core(self, device: DeviceConfig) -> CoreParams:
        """The core configuration of one device: global core plus its overrides."""
        return replace_validated(self.core, device.core, f"devices.{device.name}.core", self.source)


# --------------------------------------------------------------------------
# loading and validation


class _StrictConstructor(yaml.constructor.SafeConstructor):
    """PyYAML's safe constructor without duplicate keys and merge keys (<<)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    raise ConstructorError(None, None, "merge keys (<<) are not allowed",
                                           key_node.start_mark)
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:
                    continue    # an unhashable key: the base class reports it
                if first is not None:
                    raise ConstructorError(None, None, f"duplicate key {brief(key)} (first on "
                                           f"line {first})", key_node.start_mark)
                seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep)


# libyaml's parser when PyYAML has it (20 times faster than the Python one), the same rules
_Parser = yaml.cyaml.CParser if yaml.__with_libyaml__ else None
if _Parser is not None:
    class StrictLoader(_Parser, _StrictConstructor, yaml.resolver.Resolver):
        def __init__(self, stream):
            _Parser.__init__(self, stream)
            _StrictConstructor.__init__(self)
            yaml.resolver.Resolver.__init__(self)
else:   # pragma: no cover - PyYAML built without libyaml
    class StrictLoader(yaml.reader.Reader, yaml.scanner.Scanner, yaml.parser.Parser,
                       yaml.composer.Composer, _StrictConstructor, yaml.resolver.Resolver):
        def __init__(self, stream):
            yaml.reader.Reader.__init__(self, stream)
            yaml.scanner.Scanner.__init__(self)
            yaml.parser.Parser.__init__(self)
            yaml.composer.Composer.__init__(self)
            _StrictConstructor.__init__(self)
            yaml.resolver.Resolver.__init__(self)


def _check_events(text: str) -> None:
    """Anchors and aliases (a billion laughs expands from a few of them) and nesting
    deeper than MAX_DEPTH are errors, found in the parser's events before any node is
    built (the composer recurses, and the expansion happens when a value is used)."""
    depth = 0
    for event in yaml.parse(text, Loader=StrictLoader):
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
            kind = "alias *" if isinstance(event, yaml.AliasEvent) else "anchor &"
            raise ComposerError(None, None, f"{kind}{event.anchor[:40]}: anchors and aliases "
                                "are not allowed", event.start_mark)
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                raise ComposerError(None, None, f"nested deeper than {MAX_DEPTH} levels",
                                    event.start_mark)
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def load_yaml(text: str) -> Any:
    """The value of one YAML document by the strict rules (yaml.YAMLError if broken)."""
    _check_events(text)
    return yaml.load(text, Loader=StrictLoader)


def assignments(items, option: str, sep: str = "=") -> dict:
    """Settings from command-line items ``KEY=VALUE`` (``sep`` between), each value read as
    YAML (0.3, true, acc), for overrides on top of a configuration; ConfigError names a
    malformed item. Whether the keys are settings is the configuration's check."""
    out = {}
    for item in items:
        key, eq, value = item.partition(sep)
        if not eq or not key.strip():
            raise ConfigError(f"{option}: expected KEY{sep}VALUE, got {item!r}")
        try:
            out[key.strip()] = load_yaml(value)
        except (yaml.YAMLError, ConfigError) as exc:
            raise ConfigError(f"{option}: {key.strip()}: not a value ({str(exc).splitlines()[0][:80]})") from None
    return out


def read_text(path: str | Path, what: str = "", max_bytes: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``max_bytes``, or a one-line ConfigError.

    A FIFO would block the daemon's start for ever, /dev/zero never ends and a
    device or directory is no configuration: only regular files are read, and
    opening never waits (O_NONBLOCK).
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot read{what}: {getattr(exc, 'strerror', None) or exc}") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = ("a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
                else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a socket")
        raise ConfigError(f"{path}: is {kind}, not a regular file{what}")
    with os.fdopen(fd, "rb") as f:
        try:
            data = f.read(max_bytes + 1)
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read{what}: {exc.strerror}") from None
    if len(data) > max_bytes:
        raise ConfigError(f"{path}: larger than {max_bytes} bytes: not a{what or ' configuration'} file")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start} is {data[exc.start]:#04x})") from None
    if "\0" in text:
        raise ConfigError(f"{path}: holds NUL bytes: not a text file")
    return text


def read_yaml(path: str | Path, what: str = "") -> Any:
    """A YAML file's content, or a one-line ConfigError naming the file (and line)."""
    text = read_text(path, what)
    try:
        return load_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}:{where} not valid YAML: {problem}") from None
    except (ValueError, OverflowError, RecursionError) as exc:   # e.g. an int of 10**5 digits
        raise ConfigError(f"{path}: not a usable YAML value: {str(exc).split(';')[0][:100]}") from None


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> Config:
    """Load and validate a configuration file (None: the built-in settings, no devices).

    An empty file (nothing, only comments, ``---``) is an error: a truncated
    file must not start a daemon with defaults. A relative ``core.calibration``
    (global or of a device) is relative to the file that names it, as in every
    configuration format a service reads from /etc: the daemon's working
    directory is not the configuration's."""
    data: dict = {}
    source = "<defaults>"
    if path is not None:
        source = str(path)
        data = read_yaml(path)
        if data is None:
            raise ConfigError(f"{source}: empty: no configuration in it (see config/imud.yaml)")
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: top level must be a mapping, got {type(data).__name__}")
        data = _files_beside(data, Path(path).resolve().parent, source)
    if overrides:
        data = {**data, **overrides}
    return config_from_dict(data, source)


def _files_beside(data: dict, base: Path, source: str) -> dict:
    """``data`` with every ``core.calibration`` made absolute: ``~`` expanded, a relative
    path against ``base`` (values of the wrong type are left for validation to name)."""
    def fix(core):
        cal = core.get("calibration") if isinstance(core, dict) else None
        if isinstance(cal, str) and cal:
            try:
                path = Path(cal).expanduser()
            except RuntimeError:   # ~user of no such user
                raise ConfigError(f"{source}: core.calibration {brief(cal)}: no home directory "
                                  "for that user") from None
            return {**core, "calibration": str(base / path)}
        return core

    data = {**data, "core": fix(data.get("core"))} if "core" in data else dict(data)
    if isinstance(data.get("devices"), list):
        data["devices"] = [{**d, "core": fix(d.get("core"))} if isinstance(d, dict) and "core" in d
                           else d for d in data["devices"]]
    return data


def config_from_dict(data: dict, source: str = "<dict>") -> Config:
    data = dict(data)
    preset = data.get("preset", "default")
    if not isinstance(preset, str) or preset not in CORE_PRESETS:
        raise ConfigError(f"{source}: preset: unknown preset {brief(preset)} "
                          f"(known: {', '.join(CORE_PRESETS)})")
    core = data.get("core")
    if core is not None and not isinstance(core, dict):
        raise ConfigError(f"{source}: core: expected a mapping of core settings, got {brief(core)}")
    data["core"] = {**CORE_PRESETS[preset], **(core or {})}
    devices = data.pop("devices", None)
    cfg = build(Config, data, "", source)
    if devices is not None:
        if not isinstance(devices, list) or not devices:
            raise ConfigError(f"{source}: devices: expected a non-empty list of device entries")
        if len(devices) > MAX_DEVICES:
            raise ConfigError(f"{source}: devices: {len(devices)} entries, at most {MAX_DEVICES}")
        cfg.devices = [build_device(d, f"devices[{i}]", source) for i, d in enumerate(devices)]
    names = [d.name for d in cfg.devices]
    if len(set(names)) != len(names):
        raise ConfigError(f"{source}: devices: names must be unique, got {brief(names)}")
    cfg.source = source
    for dev in cfg.devices:
        cfg.device_core(dev)  # validate overrides now, not when the device starts
    return cfg


def build_device(data: Any, where: str, source: str) -> DeviceConfig:
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: {where}: expected a mapping, got {brief(data)}")
    kind = data.get("kind")
    if not isinstance(kind, str) or kind not in DEVICE_KINDS:
        what = "no kind" if kind is None else f"unknown device kind {brief(kind)}"
        raise ConfigError(f"{source}: {where}.kind: {what} (known: {', '.join(DEVICE_KINDS)}; "
                          "fake is the simulated one)")
    if kind == "fake":
        model = data.get("sensor", "1044_0")
        if not isinstance(model, str) or model not in FAKE_SENSOR_MODELS:
            raise ConfigError(f"{source}: {where}.sensor: unknown sensor model {brief(model)} "
                              f"(known: {', '.join(FAKE_SENSOR_MODELS)})")
        data = {**FAKE_SENSOR_MODELS[model], **data}
    return build(DEVICE_KINDS[kind].config, data, where, source)
