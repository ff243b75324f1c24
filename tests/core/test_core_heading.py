"""initial_yaw robot (sec. 4.2.2): yaw(0) of a motion is the robot's heading, Yaw_Robot.

The thesis set the Volksbot's heading from the robot at the start of each
motion phase; imud takes it from ``robot_heading`` for the first motion after
it is set and keeps the filter's change of heading for later ones.
"""

import math

import numpy as np

from core_synth import REPO, cfg
from imud import schema as L
from imud.calibration.files import load_calibration
from imud.core.pipeline import Core
from imud.devices.sensor_model import SensorErrors, sensor_samples
from imud.devices.trajectories import make_trajectory
from imud.rotation.arrays import quat_rotate

THESIS_CAL = REPO / "config" / "calibration" / "thesis-phidgets-imu1-kuka.yaml"
RATE = 250.0


def drive(preset="volksbot", name="volksbot_straight_fast", **changes):
    tr = make_trajectory(name, RATE)
    c = cfg(preset, calibration=str(THESIS_CAL), **changes)
    core = Core(c, RATE, load_calibration(THESIS_CAL))
    return tr, core, sensor_samples(tr, SensorErrors(), 0)


def test_first_motion_starts_at_the_robot_heading_and_the_path_turns_with_it():
    heading = 1.0
    tr, core, data = drive(robot_heading=heading)
    out, segs = core.process(data)
    start = np.flatnonzero(out[:, L.OUT["flags"]].astype(int) & L.FLAG_MOTION_START)[0]
    assert abs(out[start, L.OUT["yaw"]] - heading) < 1e-9
    # the first segment (the acceleration: the thesis's detector ends it at the cruise)
    # points along the robot's heading, in the planar frame's east/north
    d = segs[0, [L.SEG["disp_x"], L.SEG["disp_y"]]]
    assert np.hypot(*d) > 0.3 and abs(math.atan2(d[1], d[0]) - heading) < 0.02
    # with the filter's heading (about 0 here) the same drive points east, as long
    _, core_f, _ = drive(initial_yaw="filter")
    _, segs_f = core_f.process(data)
    d_f = segs_f[0, [L.SEG["disp_x"], L.SEG["disp_y"]]]
    assert abs(math.atan2(d_f[1], d_f[0])) < 0.02
    assert abs(np.hypot(*d) - np.hypot(*d_f)) < 1e-9


def test_later_motions_keep_the_heading_change_and_a_new_heading_re_anchors():
    tr, core, data = drive(name="volksbot_curve", robot_heading=0.5)
    half = len(data) // 2
    out1, _ = core.process(data[:half])
    s = core.get_state()["state"][0]
    assert s["heading_set"] == 1 and abs(s["heading_off"] - 0.5) < 0.05
    off = float(s["heading_off"])
    core.set_params(core.validate({"robot_heading": 0.5}))   # unchanged: anchor kept
    assert core.get_state()["state"][0]["heading_set"] == 1
    core.set_params(core.validate({"robot_heading": -2.0}))  # the robot says where it points now
    assert core.get_state()["state"][0]["heading_set"] == 0
    core.process(data[half:])
    assert core.get_state()["state"][0]["heading_off"] != off


def test_the_robot_heading_leaves_the_offsets_learned_at_rest_alone():
    """The heading turn belongs to the motion's own attitude: the offsets learned at rest stay
    in the filter's earth frame (the next rest's arel and every later motion use them).
    Turning them in place turned them again at each start a short rest did not re-learn them."""
    changes = dict(offset_mode="rest", frame="earth", orientation_in_motion="gyro")
    _, core_r, data = drive(name="volksbot_curve", robot_heading=1.0, **changes)
    _, core_f, _ = drive(name="volksbot_curve", initial_yaw="filter", **changes)
    out_r, segs_r = core_r.process(data)
    core_f.process(data)
    s_r, s_f = core_r.get_state()["state"][0], core_f.get_state()["state"][0]
    assert s_r["heading_set"] == 1 and np.any(s_r["off_earth"] != 0.0)
    assert np.array_equal(s_r["off_earth"], s_f["off_earth"])
    assert np.array_equal(s_r["off_sensor"], s_f["off_sensor"])
    # what the segment integrated with is the rest's offsets turned by the robot's heading
    h = 0.5 * float(s_r["heading_off"])
    qz = np.array([math.cos(h), 0.0, 0.0, math.sin(h)])
    last = segs_r[-1, [L.SEG["off_x"], L.SEG["off_y"], L.SEG["off_z"]]]
    assert np.allclose(last, quat_rotate(qz, s_f["off_earth"]), atol=1e-12)


def test_with_vqf_in_motion_the_robot_heading_changes_nothing():
    """orientation_in_motion filter: the motion's attitude is VQF's own, heading included; the
    robot's heading turned only the start sample, the velocity guard's turn and the offsets
    removed from it, which moved the positions by centimetres."""
    changes = dict(offset_mode="rest", frame="earth", vqf_motion_hold=0.5)
    _, core_r, data = drive("default", robot_heading=1.0, initial_yaw="robot", **changes)
    _, core_f, _ = drive("default", initial_yaw="filter", **changes)
    out_r, segs_r = core_r.process(data)
    out_f, segs_f = core_f.process(data)
    starts = out_r[:, L.OUT["flags"]].astype(int) & L.FLAG_MOTION_START
    assert starts.any() and core_r.get_state()["state"][0]["heading_set"] == 0
    assert np.array_equal(out_r, out_f, equal_nan=True) and np.array_equal(segs_r, segs_f, equal_nan=True)
