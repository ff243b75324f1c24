"""Velocity and distance by integration, and the zero-velocity correction (sec. 3.4.4-3.4.6, 4.2.2).

The acceleration integrated (``integration_acc``) is a_rel with the offsets
in use removed: in the sensor frame a - |g| u - offset (sec. 3.4.4, 3.4.5;
the thesis's, valid for a constant orientation), in the earth frame
R(q) a - [0, 0, |g|] - offset_earth, and in the planar frame (sec. 4.2.2)
the sensor-frame a_rel with the segment's offsets held. With the offset
model (sec. 4.1.2) the offsets are the model's at the current pitch/roll.

Integration (``integrate``, sec. 3.4.6, semi-implicit as the thesis sums:
v_n = v_n-1 + a dt, s_n = s_n-1 + v_n dt) in the integration frame, and the
cumulative earth position (sensor frame: each increment rotated by the
current orientation; planar: s_x += v_x cos(yaw) dt, s_y += v_x sin(yaw) dt).

Zero-velocity correction at a segment end (``close_segment``, rest declared
at sample e): the velocity drift is modelled as linear in time from 0 just
before the first motion sample (t0) to v_end at the last one,
v_zv(t) = v(t) - v_end (t - t0)/T. Its effect on displacement and earth
position is exact from running sums (S0 = sum tau dt, S1 = sum tau P dt, P
the matrix taking v to the position increment), so no sample needs to be kept
for it; the corrected path length needs the velocities and is computed from a
bounded buffer (``zv_buffer`` s: ``zvb`` rows of v, tau, dt), NaN for longer
segments. The correction appears in the segment table (disp_zv, path_zv)
and, with zero_velocity on, in dist/path and pos_e/n/u from the first rest
sample on: per-sample values stay causal.
"""

from __future__ import annotations

import math

from numba import njit

from imud import schema as L
from imud.core.offset_model import offset_model_at
from imud.core.records import FRAME_EARTH, FRAME_PLANAR, FRAME_SENSOR, OFFMODE_MODEL
from imud.core.vec import get3
from imud.rotation.scalar import euler_from_quat, quat_rotate
from imud.core.jit import INLINE, NJ

ZV_COLS = 5   # zero-velocity buffer columns: v_x, v_y, v_z, tau = t - t0, dt
_S = L.SEG
S_SEG, S_T0, S_T1, S_DUR, S_G = _S["seg"], _S["t_start"], _S["t_end"], _S["duration"], _S["gravity"]
S_OFF, S_VEND, S_DISP, S_PATH = _S["off_x"], _S["v_end_x"], _S["disp_x"], _S["path"]
S_DISPZV, S_PATHZV = _S["disp_zv_x"], _S["path_zv"]


@njit(**INLINE)
def integration_acc(p, cal, s, q, r, acc, integrating):
    """a_rel in the integration frame with the offsets in use removed, m/s^2."""
    if p.offset_mode == OFFMODE_MODEL:
        if p.frame == FRAME_PLANAR and integrating:
            o = get3(s.seg_off)   # held during the motion (sec. 4.2.2)
        else:
            roll, pitch, _ = euler_from_quat(q)
            o = offset_model_at(cal.offset_model, pitch, roll)
            if p.frame == FRAME_EARTH:
                o = quat_rotate(q, o)
    elif integrating:
        o = get3(s.seg_off)       # the motion's own (motion.segment_offsets)
    elif p.frame == FRAME_EARTH:
        o = get3(s.off_earth)
    else:
        o = get3(s.off_sensor)
    if p.frame == FRAME_EARTH:
        ex, ey, ez = quat_rotate(q, acc)
        return ex - o[0], ey - o[1], ez - s.gravity - o[2]
    return r[0] - o[0], r[1] - o[1], r[2] - o[2]


@njit(**INLINE)
def integrate(p, c, s, zvb, t, dt, q, arel):
    """One motion sample into velocity, displacement, path, position and the correction's sums."""
    vx = s.vel[0] + arel[0] * dt
    vy = s.vel[1] + arel[1] * dt
    vz = s.vel[2] + arel[2] * dt
    s.vel[0], s.vel[1], s.vel[2] = vx, vy, vz
    if c.guard_hold > 0:
        for k in range(3):
            s.guard_acc[k] += (arel[k] - s.guard_acc[k]) * c.guard_ema
            s.guard_acc_last[k] = arel[k]
    tau_dt = (t - s.zv_t0) * dt
    if p.frame == FRAME_EARTH:
        px, py, pz = vx * dt, vy * dt, vz * dt
        s.dist[0] += px
        s.dist[1] += py
        s.dist[2] += pz
        s.path += math.sqrt(vx * vx + vy * vy + vz * vz) * dt
        for k in range(3):
            s.zv_s1[k, k] += tau_dt
    elif p.frame == FRAME_SENSOR:
        px, py, pz = sensor_step(s, q, vx, vy, vz, dt, tau_dt)
    else:
        cyaw, syaw = math.cos(s.eul[2]), math.sin(s.eul[2])
        px, py, pz = vx * cyaw * dt, vx * syaw * dt, 0.0
        s.dist[0] += px
        s.dist[1] += py
        s.path += abs(vx) * dt
        s.zv_s1[0, 0] += tau_dt * cyaw
        s.zv_s1[1, 0] += tau_dt * syaw
    s.pos[0] += px
    s.pos[1] += py
    s.pos[2] += pz
    s.zv_s0 += tau_dt
    s.zv_t_last = t
    nb = s.zv_count
    if nb < zvb.shape[0]:
        zvb[nb, 0], zvb[nb, 1], zvb[nb, 2] = vx, vy, vz
        zvb[nb, 3] = t - s.zv_t0
        zvb[nb, 4] = dt
    s.zv_count = nb + 1


@njit(**NJ)
def sensor_step(s, q, vx, vy, vz, dt, tau_dt):
    """Sensor frame (sec. 3.4.6): the displacement per axis, and the position increment R(q) v dt."""
    s.dist[0] += vx * dt
    s.dist[1] += vy * dt
    s.dist[2] += vz * dt
    s.path += math.sqrt(vx * vx + vy * vy + vz * vz) * dt
    # the columns of R(q), and S1 += tau R dt
    r00, r10, r20 = quat_rotate(q, (1.0, 0.0, 0.0))
    r01, r11, r21 = quat_rotate(q, (0.0, 1.0, 0.0))
    r02, r12, r22 = quat_rotate(q, (0.0, 0.0, 1.0))
    s1 = s.zv_s1
    s1[0, 0] += tau_dt * r00
    s1[0, 1] += tau_dt * r01
    s1[0, 2] += tau_dt * r02
    s1[1, 0] += tau_dt * r10
    s1[1, 1] += tau_dt * r11
    s1[1, 2] += tau_dt * r12
    s1[2, 0] += tau_dt * r20
    s1[2, 1] += tau_dt * r21
    s1[2, 2] += tau_dt * r22
    return ((r00 * vx + r01 * vy + r02 * vz) * dt, (r10 * vx + r11 * vy + r12 * vz) * dt,
            (r20 * vx + r21 * vy + r22 * vz) * dt)


@njit(**NJ)
def close_segment(p, s, segs, n_seg, zvb, t):
    """The motion segment ends at its first rest sample t: table row ``segs[n_seg]``, zero-velocity correction."""
    T = s.zv_t_last - s.zv_t0
    k = 1.0 / T if T > 0.0 else 0.0
    vx, vy, vz = s.vel[0], s.vel[1], s.vel[2]
    s1 = s.zv_s1
    # position correction S1 v_end / T
    cx = (s1[0, 0] * vx + s1[0, 1] * vy + s1[0, 2] * vz) * k
    cy = (s1[1, 0] * vx + s1[1, 1] * vy + s1[1, 2] * vz) * k
    cz = (s1[2, 0] * vx + s1[2, 1] * vy + s1[2, 2] * vz) * k
    if p.frame == FRAME_PLANAR:
        dx, dy, dz = cx, cy, cz
    else:
        s0 = s.zv_s0 * k
        dx, dy, dz = vx * s0, vy * s0, vz * s0
    path_zv = corrected_path(p, s, zvb, k)
    row = segs[n_seg]
    row[S_SEG] = s.seg_no
    row[S_T0] = s.motion_t0
    row[S_T1] = t
    row[S_DUR] = t - s.motion_t0
    row[S_G] = s.gravity
    for j in range(3):
        row[S_OFF + j] = s.seg_off[j]
        row[S_VEND + j] = s.vel[j]
        row[S_DISP + j] = s.dist[j]
    row[S_PATH] = s.path
    row[S_DISPZV] = s.dist[0] - dx
    row[S_DISPZV + 1] = s.dist[1] - dy
    row[S_DISPZV + 2] = s.dist[2] - dz
    row[S_PATHZV] = path_zv
    if p.zero_velocity:
        s.pos[0] -= cx
        s.pos[1] -= cy
        s.pos[2] -= cz
        s.dist[0] -= dx
        s.dist[1] -= dy
        s.dist[2] -= dz
        if math.isfinite(path_zv):
            s.path = path_zv
    for j in range(3):
        s.vel[j] = 0.0
    s.seg_no += 1
    s.n_segments += 1


@njit(**NJ)
def corrected_path(p, s, zvb, k):
    """Path length after the zero-velocity correction, from the buffered velocities (NaN if they did not fit)."""
    nb = s.zv_count
    if nb > zvb.shape[0]:
        return math.nan
    vx, vy, vz = s.vel[0], s.vel[1], s.vel[2]
    acc = 0.0
    for j in range(nb):
        f = zvb[j, 3] * k
        ex = zvb[j, 0] - vx * f
        if p.frame == FRAME_PLANAR:
            acc += abs(ex) * zvb[j, 4]
        else:
            ey = zvb[j, 1] - vy * f
            ez = zvb[j, 2] - vz * f
            acc += math.sqrt(ex * ex + ey * ey + ez * ez) * zvb[j, 4]
    return acc
