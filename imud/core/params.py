"""The core's parameters: every value it is configured with, its unit and default.

``CoreParams`` is what the ``core:`` section of a configuration file holds
(imud/config.py reads it) and what ``Core(params, rate_hz, calibration)``
takes (imud/core/pipeline.py turns it into the kernel's records). Presets
are named sets of values applied before the file's own.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from imud.settings import setting




@dataclass
class CoreParams:
    """Parameters of the numerical core (sec. 2.3, 3.4, 4.1.2, 4.2.2).

    The thesis states no values for epsilon1, epsilon2 and n (sec. 3.4.1):
    the defaults are chosen for low-cost MEMS accelerometers (white noise
    around 0.03-0.07 m/s^2 per sample), where a range of 0.6 m/s^2 is well
    above the noise's peak-to-peak over minutes of rest. The default preset
    instead sets them from the noise measured at rest (``thresholds: noise``,
    imud/core/kernel.py), so a 280 ug sensor sees 0.1 m/s^2 motions too.
    """

    estimator: str = setting("vqf", "the continuously running orientation filter: vqf (Laidig & "
                             "Seel 2023: inclination from the accelerometer low-passed in an "
                             "almost-inertial frame, heading from the magnetometer with "
                             "disturbance rejection, gyro bias estimated in motion and at rest; "
                             "imud/core/vqf.py) or madgwick (sec. 2.3, gain beta)",
                             choices=("vqf", "madgwick"))
    orientation_in_motion: str = setting("filter", "the published orientation during motion: "
                                         "filter (the running estimator throughout) or gyro "
                                         "(sec. 3.4.3: the gyro alone from the filter's value "
                                         "at the motion start, ``propagation``)",
                                         choices=("filter", "gyro"))
    vqf_tau_acc: float = setting(3.0, "VQF: time constant of the accelerometer low-pass in the "
                                 "almost-inertial frame (how long the inclination trusts the gyro)",
                                 "s", lo=0.01, hi=1000.0)
    vqf_tau_acc_rest: float = setting(0.5, "VQF (not in the paper): the same while the sensor rests "
                                      "(imud's rest and VQF's rest detection agree): at rest the "
                                      "accelerometer measures gravity itself (imud/core/filter.py); "
                                      "0 = vqf_tau_acc always", "s", lo=0.0, hi=1000.0)
    vqf_tau_mag: float = setting(9.0, "VQF: time constant of the heading correction by the "
                                 "magnetometer", "s", lo=0.01, hi=1000.0)
    vqf_motion_hold: float = setting(30.0, "VQF, for dead reckoning (not in the paper): at most this "
                                     "long after each start from rest, and until the tilt has "
                                     "changed by 30 deg, gravity removal and integration keep "
                                     "the inclination of the rest (the gyro alone): accelerations "
                                     "from rest have not averaged out yet (imud/core/filter.py); "
                                     "the published orientation is VQF's; 0 = VQF's throughout",
                                     "s", lo=0.0, hi=3600.0)
    vqf_motion_bias: bool = setting(True, "VQF: estimate the gyro bias in motion (from the "
                                    "inclination correction)")
    vqf_rest_bias: bool = setting(True, "VQF: detect rest and estimate the gyro bias there")
    vqf_mag_rejection: bool = setting(True, "VQF: detect magnetic disturbances and reject them")
    filter: str = setting("auto", "orientation filter: auto (9D whenever a sample has a "
                          "magnetometer reading, else 6D), 6d (gyro+acc only) or 9d (same as "
                          "auto, stated explicitly)", choices=("auto", "6d", "9d"))
    beta: float = setting(0.1, "Madgwick filter gain (sec. 2.3)", "rad/s", lo=0.0, hi=10.0)
    epsilon1: float = setting(0.6, "rest -> motion when any axis's range of the rest signal "
                              "(rest_signal) since rest began exceeds this (sec. 3.4.1)", "m/s^2",
                              lo=0.0)
    epsilon2: float = setting(0.4, "motion -> rest when every axis's range over the last n "
                              "samples is below this (sec. 3.4.1)", "m/s^2", lo=0.0)
    n: int = setting(75, "samples that must lie within epsilon2 before rest is declared "
                     "(sec. 3.4.1); also the shortest motion", "samples", lo=1, hi=100000)
    rest_window: float = setting(0.0, "the window n as a time instead of a count: a quiet stretch "
                                 "this long declares rest (then n = round(rest_window x rate)); "
                                 "0 = n samples, as the thesis counts them", "s", lo=0.0, hi=60.0)
    thresholds: str = setting("fixed", "rest/motion thresholds: fixed (epsilon1, epsilon2 as "
                              "set, the thesis's) or noise (per axis k*sigma of the "
                              "accelerometer noise measured at rest, learned causally; "
                              "epsilon1/epsilon2 until the first rest >= 1 s; k from a "
                              "false-alarm bound, see imud/core/rest.py)",
                              choices=("fixed", "noise"))
    epsilon1_min: float = setting(0.01, "noise thresholds: smallest epsilon1 (a few LSB of the "
                                  "quantised reading, for a sigma measured near 0)", "m/s^2",
                                  lo=0.0)
    epsilon2_min: float = setting(0.01, "noise thresholds: smallest epsilon2", "m/s^2", lo=0.0)
    rest_velocity: bool = setting(False, "velocity guard (not in the thesis): no rest while the "
                                  "integrated speed exceeds |epsilon2| x the motion's duration "
                                  "(more than an undetectably small acceleration could build "
                                  "up) or a steady a_rel above |epsilon2| brakes it, so a "
                                  "constant-speed cruise or a gentle braking stays one motion")
    rest_velocity_hold: float = setting(10.0, "velocity guard: most quiet time it keeps as motion in "
                                        "one motion, counted across interruptions (bounds what "
                                        "a drifting speed can hold)", "s", lo=0.0, hi=3600.0)
    rest_velocity_acc: float = setting(0.025, "velocity guard: the acceleration error the speed "
                                       "bound allows for (tilt and offsets; 0.025 m/s^2 is 0.15 deg "
                                       "of tilt): a quiet window is a cruise only while |v| > 3 x "
                                       "(this + the turned bias below) x the time since the motion "
                                       "started", "m/s^2", lo=0.0, hi=10.0)
    rest_velocity_bias: float = setting(0.03, "velocity guard: the accelerometer bias a turn uncovers "
                                        "(hidden in the tilt at rest, it errs by 2 b |sin(turn/2)| "
                                        "once the sensor has turned)", "m/s^2", lo=0.0, hi=10.0)
    rest_signal: str = setting("acc", "what the rest/motion machine watches: arel (the "
                               "thesis's gravity-free acceleration, sec. 3.4.1; follows the "
                               "filter's tilt) or acc (the raw accelerometer: a rotation "
                               "counts as motion and a wandering filter tilt cannot start one)",
                               choices=("arel", "acc"))
    rest_gyr: float = setting(0.0, "optional gyro criterion (not in the thesis): motion also "
                              "starts when |gyr| exceeds this, and rest needs |gyr| below it "
                              "for n samples; 0 = off (the thesis's detector)", "rad/s", lo=0.0)
    gravity_min_rest: float = setting(1.0, "shortest rest phase the gravity magnitude is "
                                      "re-learned from (sec. 3.4.2)", "s", lo=0.0)
    gravity_init: float = setting(9.80665, "gravity magnitude used until the first rest phase "
                                  "long enough to learn it, unless core.calibration holds one "
                                  "(then that)", "m/s^2", lo=1.0, hi=20.0)
    gravity_store: bool = setting(False, "write the |g| last learned at rest into "
                                  "core.calibration when the device stops, so the next start "
                                  "uses it (sec. 3.4.2: the thesis stores it in a file)")
    offset_min_rest: float = setting(1.0, "shortest rest phase the offsets are re-learned "
                                     "from (sec. 3.4.5 re-learns at every switch: 0); shorter "
                                     "rests keep the previous offsets", "s", lo=0.0)
    propagation: str = setting("quaternion", "orientation during motion from the gyro alone "
                               "(sec. 3.4.3): euler (the thesis's Euler-rate matrix) or "
                               "quaternion (exact quaternion integration, no gimbal lock)",
                               choices=("euler", "quaternion"))
    frame: str = setting("earth", "integration frame (sec. 3.4.6): sensor (the thesis's, valid "
                         "for constant orientation), earth (a_rel rotated to ENU) or planar "
                         "(ground vehicle, sec. 4.2.2: roll/pitch held, x/y from v_x and yaw)",
                         choices=("sensor", "earth", "planar"))
    gyro_bias_rest: bool = setting(True, "learn the gyro bias as the mean rate of each rest "
                                   "phase >= gravity_min_rest and subtract it in the gyro-only "
                                   "propagation during motion (not in the thesis; the filter "
                                   "itself gets raw rates)")
    tilt_from_rest: bool = setting(True, "at each motion start take roll/pitch from the "
                                   "rest phase's mean accelerometer (heading from the filter) "
                                   "instead of the filter's, whose tilt a disturbed "
                                   "magnetometer or recent motion pulls (not in the thesis)")
    zero_velocity: bool = setting(True, "remove the linear velocity drift of each motion "
                                  "segment at its end (v(end) = 0) and correct its "
                                  "displacement and the cumulative position")
    zv_buffer: float = setting(120.0, "longest motion segment whose corrected path length is "
                               "computed sample by sample (longer: displacement still "
                               "corrected exactly, path_zv NaN)", "s", lo=0.0, hi=3600.0)
    offset_mode: str = setting("rest", "accelerometer offsets: rest (mean a_rel of the last "
                               "rest phase, sec. 3.4.5) or model (orientation-dependent "
                               "model of sec. 4.1.2 from the calibration file)",
                               choices=("rest", "model"))
    calibration: str = setting("", "calibration file (imud calibrate) applied to this "
                               "device: gyro bias, magnetometer correction, offset model; "
                               "a relative path is relative to the configuration file; "
                               "empty = none")
    initial_yaw: str = setting("filter", "heading at a motion start (sec. 3.4.3): filter (the "
                               "filter's yaw) or robot (sec. 4.2.2: the first motion after "
                               "robot_heading is set starts at that heading, later ones keep "
                               "the filter's change of heading since; only where the motion's "
                               "orientation is the gyro's: orientation_in_motion gyro or the "
                               "planar frame)", choices=("filter", "robot"))
    robot_heading: float = setting(0.0, "initial_yaw robot: the robot's heading (Yaw_Robot of "
                                   "sec. 4.2.2), ENU yaw from east; setting it at run time "
                                   "re-anchors the next motion start", "rad", lo=-6.2832,
                                   hi=6.2832)
    earth_frame: str = setting("ENU", "earth frame of quaternions and positions (only ENU: "
                               "x east, y north, z up)", choices=("ENU",))
    max_dt_factor: float = setting(10.0, "a time step above this many nominal periods is a "
                                   "gap: the sample is skipped and flagged", lo=1.0)


CORE_PRESETS: dict[str, dict[str, Any]] = {
    # best mode: 9D when there is a magnetometer, quaternion propagation,
    # earth frame, zero-velocity correction, offsets only from rests >= 1 s;
    # rest/motion on the raw accelerometer with noise-adaptive thresholds and
    # the velocity guard; gyro bias and motion-start tilt from each rest
    "default": {"estimator": "vqf", "orientation_in_motion": "filter", "rest_window": 0.25,
                "rest_gyr": 0.035,
                "filter": "auto", "propagation": "quaternion", "frame": "earth",
                "zero_velocity": True, "offset_mode": "rest", "offset_min_rest": 1.0,
                "gyro_bias_rest": True, "tilt_from_rest": False, "rest_signal": "acc",
                "thresholds": "noise", "rest_velocity": True},
    # the thesis's choices: Madgwick at motion start, Euler-rate gyro
    # propagation, sensor-frame integration, no correction, rest offsets. The
    # rest/motion thresholds are the 1044_0's at 250 Hz, derived from its noise
    # at rest (docs/experiments.md, "Thresholds"; imud.calibration.thresholds):
    # epsilon1 1.5 x the largest range of 60 s of rest, epsilon2 1.5 x the largest
    # range of n samples of rest, n one second; the detector watches the raw
    # accelerometer, which at rest is a_rel + |g| u with u constant (the thesis's
    # a_rel through the Madgwick filter follows a slow acceleration onset and
    # jitters 0.07-0.09 m/s^2 at rest, so the 30 % and half-speed motions would
    # start late or never)
    "thesis": {"estimator": "madgwick", "orientation_in_motion": "gyro",
               "propagation": "euler", "frame": "sensor", "zero_velocity": False,
               "gyro_bias_rest": False, "tilt_from_rest": False, "rest_signal": "acc",
               "offset_mode": "rest", "offset_min_rest": 0.0, "rest_gyr": 0.0,
               "thresholds": "fixed", "rest_velocity": False, "initial_yaw": "filter",
               "epsilon1": 0.04, "epsilon2": 0.035, "n": 250, "gravity_store": True},
}
# the thesis's Volksbot method (sec. 4.2.2): as "thesis", in the planar frame (roll,
# pitch held, yaw from the gyro, s from v_x and yaw), the orientation-dependent offset
# of sec. 4.1.2 (needs core.calibration with an offset model) and yaw(0) from the
# robot's heading (core.robot_heading)
CORE_PRESETS["volksbot"] = {**CORE_PRESETS["thesis"], "frame": "planar", "offset_mode": "model",
                            "initial_yaw": "robot"}
