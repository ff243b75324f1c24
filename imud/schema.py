"""The column schema of the arrays that cross the core's edge (input, output, segments).

Everything downstream (daemon, wire, files, evaluation) uses these names, so
a column is renamed in one place only. Units and frames follow
../shared/design/CONVENTIONS.md: SI units, rad, quaternion [w, x, y, z]
rotating sensor-frame vectors into the earth frame (ENU).

Input block: float64 array (N, len(IN_COLS)); ``mag_*`` are NaN when the
sample carries no magnetometer reading (a missing reading is not an error).
"""

IN_COLS = ["t", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z", "mag_x", "mag_y", "mag_z"]
IN_T = 0
IN_ACC = slice(1, 4)
IN_GYR = slice(4, 7)
IN_MAG = slice(7, 10)
N_IN = len(IN_COLS)

# Sample rates the core runs at (Hz): a file or device claiming another is refused,
# before 1e-320 Hz or 1e308 Hz reaches the core's coefficients.
RATE_MIN, RATE_MAX = 0.1, 100_000.0

# Per-sample output, float64 array (N, len(OUT_COLS)). Units and frames:
OUT_DOC = {
    "t": ("s", "sample time (device clock)"),
    "qw": ("1", "orientation quaternion w (sensor to earth)"),
    "qx": ("1", "orientation quaternion x"),
    "qy": ("1", "orientation quaternion y"),
    "qz": ("1", "orientation quaternion z"),
    "roll": ("rad", "ZYX roll about x (sec. 2.3.2)"),
    "pitch": ("rad", "ZYX pitch about y"),
    "yaw": ("rad", "ZYX yaw about z"),
    "state": ("0/1", "0 rest, 1 motion (sec. 3.4.1)"),
    "arel_x": ("m/s^2", "acceleration with gravity (sec. 3.4.4) and offsets (sec. 3.4.5) removed, integration frame"),
    "arel_y": ("m/s^2", ""),
    "arel_z": ("m/s^2", ""),
    "vel_x": ("m/s", "velocity in the current motion (sec. 3.4.6), integration frame (planar: sensor); 0 at rest"),
    "vel_y": ("m/s", ""),
    "vel_z": ("m/s", ""),
    "dist_x": ("m", "displacement in the current motion (at rest: the last one's, zero-velocity corrected if on), integration frame (planar: east/north)"),
    "dist_y": ("m", ""),
    "dist_z": ("m", ""),
    "path": ("m", "path length travelled in the current motion (at rest: the last one's)"),
    "pos_e": ("m", "dead-reckoned position since start, earth frame east, held at rest"),
    "pos_n": ("m", "north"),
    "pos_u": ("m", "up"),
    "fqw": ("1", "quaternion w of the continuously running estimator (core.estimator: VQF or Madgwick; sensor to earth)"),
    "fqx": ("1", "filter quaternion x"),
    "fqy": ("1", "filter quaternion y"),
    "fqz": ("1", "filter quaternion z"),
    "flags": ("bits", "FLAG_* bits below"),
}
def _columns(doc: dict) -> tuple[list[str], dict[str, int]]:
    """(names in order, name -> column index) of a column table NAME: (unit, meaning)."""
    return list(doc), {name: i for i, name in enumerate(doc)}


OUT_COLS, OUT = _columns(OUT_DOC)
N_OUT = len(OUT_COLS)

# Columns of the offline smoother (``imud replay --smooth``, imud/smoothing.py), after
# OUT_COLS in its CSV. Non-causal: a row uses the samples after it too.
SMOOTH_DOC = {
    "sqw": ("1", "smoothed orientation quaternion w (sensor to earth): VQF forward and backward, fused, or the gyro alone between the rests where its closures are smaller"),
    "sqx": ("1", "smoothed quaternion x"),
    "sqy": ("1", "smoothed quaternion y"),
    "sqz": ("1", "smoothed quaternion z"),
    "svel_e": ("m/s", "smoothed velocity, earth frame east; 0 at rest, exactly 0 at both ends of every motion"),
    "svel_n": ("m/s", "north"),
    "svel_u": ("m/s", "up"),
    "spos_e": ("m", "smoothed position since start, earth frame east, held at rest"),
    "spos_n": ("m", "north"),
    "spos_u": ("m", "up"),
}
SMOOTH_COLS, SMOOTH = _columns(SMOOTH_DOC)

# Bits of the ``flags`` column.
FLAG_BAD_VALUE = 1      # NaN/Inf (or beyond kernel ACC_LIMIT/GYR_LIMIT) in t, acc or gyr: sample skipped
FLAG_BAD_DT = 2         # dt <= 0 or > core.max_dt_factor nominal periods: sample skipped
FLAG_NO_MAG = 4         # no magnetometer reading in this sample
FLAG_MOTION_START = 8   # first sample of a motion segment
FLAG_MOTION_END = 16    # first rest sample after a motion segment (segment report emitted)
FLAG_GRAVITY_UPDATED = 32  # gravity magnitude re-learned at this motion start (rest >= core.gravity_min_rest)

# One row per completed motion segment, float64 array (M, len(SEG_COLS)).
SEG_DOC = {
    "seg": ("1", "segment number, from 0"),
    "t_start": ("s", "first motion sample"),
    "t_end": ("s", "first rest sample after the motion"),
    "duration": ("s", ""),
    "gravity": ("m/s^2", "gravity magnitude used (sec. 3.4.2)"),
    "off_x": ("m/s^2", "offset subtracted (sec. 3.4.5), integration frame, at the segment's start"),
    "off_y": ("m/s^2", ""),
    "off_z": ("m/s^2", ""),
    "v_end_x": ("m/s", "velocity at the end, uncorrected"),
    "v_end_y": ("m/s", ""),
    "v_end_z": ("m/s", ""),
    "disp_x": ("m", "displacement, uncorrected, integration frame (planar: east/north)"),
    "disp_y": ("m", ""),
    "disp_z": ("m", ""),
    "path": ("m", "path length, uncorrected"),
    "disp_zv_x": ("m", "displacement after zero-velocity correction"),
    "disp_zv_y": ("m", ""),
    "disp_zv_z": ("m", ""),
    "path_zv": ("m", "path length after zero-velocity correction"),
}
SEG_COLS, SEG = _columns(SEG_DOC)
N_SEG = len(SEG_COLS)
