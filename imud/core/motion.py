"""The motion phase: its start, the gyro-only orientation, the quiet window, the velocity guard, its end.

REST -> MOTION at a sample (``motion_start``, sec. 3.4.2, 3.4.3, 3.4.5): what
the rest taught is learned (imud.core.rest), the initial orientation is the
filter's (``tilt_from_rest``: roll/pitch from the rest's mean specific force,
heading from the filter; not in the thesis), the switching sample is the
first motion sample (it starts the window and is integrated).

MOTION (``motion_step``): orientation from the running filter
(``orientation_in_motion: filter``) or, as the thesis does, from the gyro
alone, less the bias learned at rest (sec. 3.4.3: ``euler`` the thesis's
Euler-rate matrix, ``quaternion`` exact quaternion integration; planar:
roll/pitch held, sec. 4.2.2); the range over the last n samples vs epsilon2 (sec. 3.4.1). The
window holds motion samples only (it restarts at each motion start), so a
motion lasts at least n samples; with ``rest_gyr`` the gyro must also have
been quiet for n samples. The sample that completes a quiet window is the
first rest sample (not integrated) and closes the segment (``motion_end``).

Velocity guard (``rest_velocity``, off in thesis): an accelerometer sees
changes of acceleration, not speed: a constant-speed cruise (or a long steady
acceleration or braking) has a quiet window and would end the motion,
splitting it into accelerate/brake halves whose zero-velocity correction then
removes the cruise speed. With the guard, a quiet window does not end the
motion while |v| (|v_x| in the planar frame) exceeds 3 x (rest_velocity_acc +
2 rest_velocity_bias |sin(turn / 2)|) x (time since the motion started),
turn the largest since the start:
three times the speed error that the attitude's and the offsets' acceleration
error builds up (rest_velocity_acc, 0.025 m/s^2: 0.15 deg of tilt), plus what
the accelerometer's bias, hidden in the tilt at rest, adds once the sensor
has turned by ``turn`` (a bias b seen from a frame turned by theta errs by
2 b |sin(theta / 2)|; rest_velocity_bias 0.03 m/s^2, a MEMS part's), nor while the integrated a_rel,
averaged over n samples, exceeds |epsilon2| against v and will take longer
than a window to stop it (a.v < 0, |v|/|a| > n/rate: a gentle braking; drift
builds speed along itself, a.v > 0, and a braking about to stop is the stop),
and is steady: the average agrees with the last sample within |epsilon2| (an
average that still remembers a hard stop is no braking: it held the fake
demo's stops 0.7 s).
It only speaks for a motion that began from a rest of at least
offset_min_rest: one that began when a quiet stretch ended a motion early
(a split cruise, whose zero-velocity correction left the braking to
integrate to -v, the thesis's "hook") has no speed to trust. Bounds that end
it: it holds at most rest_velocity_hold s of quiet samples in all over one
motion (counted across interruptions, so drift cannot hold a
motion through a series of rests), and it stands aside once the tilt has
changed by more than 30 deg since the motion started (GUARD_COS_TILT): after
such a turn a gyro scale error leaks more gravity into a_rel than the bound
allows, so the speed is no evidence of a cruise (sec. 4.1.2's offset
semicircle flips the sensor by 180 deg). A wrong hold therefore lasts at most
rest_velocity_hold s, and the rest that ends it zeroes the velocity: the
machine recovers by itself (tests/core/test_soak.py).
"""

from __future__ import annotations

import math

from numba import njit

from imud import schema as L
from imud.core.gravity import remove_gravity, up_from_euler
from imud.core.integration import close_segment
from imud.core.offset_model import offset_model_at
from imud.core.propagation import euler_step, planar_yaw_step
from imud.core.records import (FRAME_EARTH, FRAME_PLANAR, GLEARN_MODEL, IN_MOTION_FILTER,
                               OFFMODE_MODEL, PROP_EULER, YAW_ROBOT)
from imud.core.rest import learn_from_rest, rest_begin
from imud.core.vec import get3, get4, put3, put4
from imud.core.window import window_block_done, window_push, window_range, window_reset
from imud.rotation.scalar import (euler_from_quat, quat_from_euler, quat_integrate_gyr, quat_mul,
                                  quat_normalize, quat_rotate, shortest_arc, up_in_sensor,
                                  wrap_pi)
from imud.core.jit import INLINE, NJ

GUARD_COS_TILT = math.cos(math.radians(30.0))  # velocity guard off beyond this tilt change


@njit(**NJ)
def motion_start(p, c, cal, s, wv, ws, t, t_prev, acc, gyr_norm, q, u, flags):
    """REST -> MOTION at this sample: (orientation, a_rel, flags)."""
    learned = learn_from_rest(p, c, s, t)
    if learned & 1:
        flags |= L.FLAG_GRAVITY_UPDATED
        s.n_gravity_updates += 1
    motion_reset(s, t, t_prev)
    s.guard_on = 1 if learned & 2 else 0   # a cruise needs a motion that began from a real rest
    tilted = False
    if p.tilt_from_rest and s.rest_count > 0 and not filter_in_motion(p):
        q, u, tilted = tilt_from_rest(s, q, u)
    if c.gravity_learning == GLEARN_MODEL and (learned & 1) and s.rest_count > 0:
        gravity_from_model(cal, s, q)
    r = remove_gravity(acc, u, s.gravity)
    window_start(p, c, s, wv, ws, acc if p.rest_on_acc else r, gyr_norm)
    if robot_heading_applies(p):
        q = heading_from_robot(p, s, q)
    put3(s.eul, euler_from_quat(q))
    put4(s.q, q)
    put4(s.motion_q0, q)
    segment_offsets(p, cal, s, q, tilted and (learned & 2) != 0)
    return q, r, flags | L.FLAG_MOTION_START


@njit(**NJ)
def motion_reset(s, t, t_prev):
    """A new motion at t: velocity guard, integrals and counters start from zero."""
    ux, uy, uz = up_in_sensor(get4(s.q))
    n = s.rest_count
    s.guard_rate = math.sqrt(s.epsilon2_now[0] ** 2 + s.epsilon2_now[1] ** 2 + s.epsilon2_now[2] ** 2)
    if n > 0:
        ux, uy, uz = s.rest_sum_up[0] / n, s.rest_sum_up[1] / n, s.rest_sum_up[2] / n
    un = math.sqrt(ux * ux + uy * uy + uz * uz)
    if un > 0.0:
        put3(s.guard_up0, (ux / un, uy / un, uz / un))
    s.guard_quiet = 0
    s.guard_turn = 0.0
    put3(s.guard_acc, (0.0, 0.0, 0.0))
    put3(s.guard_acc_last, (0.0, 0.0, 0.0))
    put3(s.vel, (0.0, 0.0, 0.0))
    put3(s.dist, (0.0, 0.0, 0.0))
    s.path = 0.0
    s.zv_s0 = 0.0
    s.zv_s1[:, :] = 0.0
    s.zv_t0 = t_prev
    s.motion_t0 = t
    s.win_count = 0
    s.quiet = 0
    s.zv_count = 0
    s.moving = 1
    s.n_motion_starts += 1


@njit(**NJ)
def tilt_from_rest(s, q, u):
    """Initial tilt from the rest phase's mean specific force (not in the thesis): (q, up,
    whether it tilted).

    The smallest rotation of the filter's q that puts the measured up axis on the
    earth's up axis; heading stays the filter's. The offsets this motion removes
    follow from that tilt (segment_offsets).
    """
    m = _rest_mean_acc(s)
    na = math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2])
    if na > 0.0:
        d = shortest_arc((m[0] / na, m[1] / na, m[2] / na), u)
        q = quat_normalize(quat_mul(q, d))
        return q, up_in_sensor(q), True
    return q, u, False


@njit(**NJ)
def _rest_mean_acc(s):
    n = s.rest_count
    return s.rest_sum_acc[0] / n, s.rest_sum_acc[1] / n, s.rest_sum_acc[2] / n


@njit(**NJ)
def heading_from_robot(p, s, q):
    """yaw(0) = Yaw_Robot (sec. 4.2.2): the orientation turned about earth z by the
    robot's heading less the filter's yaw, fixed at the first start after the heading
    was set, so later motions keep the heading change the filter saw in between (the
    motion's earth-frame offsets turn with it: segment_offsets)."""
    if s.heading_set == 0:
        s.heading_off = wrap_pi(p.robot_heading - euler_from_quat(q)[2])
        s.heading_set = 1
    return quat_normalize(quat_mul(robot_turn(s), q))


@njit(**NJ)
def robot_heading_applies(p):
    """initial_yaw robot turns the motion's attitude where that is the gyro's; the filter's
    in motion (orientation_in_motion filter) keeps its own heading, and so do its offsets."""
    return p.initial_yaw == YAW_ROBOT and not filter_in_motion(p)


@njit(**NJ)
def robot_turn(s):
    """The turn about earth z that heading_from_robot applies."""
    h = 0.5 * s.heading_off
    return math.cos(h), 0.0, 0.0, math.sin(h)


@njit(**NJ)
def gravity_from_model(cal, s, q):
    """|g| with the offset model and no reference: the rest's mean acc is |g| u + the
    model's offset at this tilt (the model was fitted to a_rel, sec. 4.1.2): |g| is what it leaves."""
    n = s.rest_count
    roll, pitch, _ = euler_from_quat(q)
    o = offset_model_at(cal.offset_model, pitch, roll)
    gx = s.rest_sum_acc[0] / n - o[0]
    gy = s.rest_sum_acc[1] / n - o[1]
    gz = s.rest_sum_acc[2] / n - o[2]
    s.gravity = math.sqrt(gx * gx + gy * gy + gz * gz)


@njit(**NJ)
def window_start(p, c, s, wv, ws, sig, gyr_norm):
    """The switching sample is the window's first motion sample."""
    window_reset(ws)
    pos = window_push(wv, ws, s.win_prefix, 0, sig[0], sig[1], sig[2])
    if pos == c.window:
        window_block_done(wv, ws)
        pos = 0
    s.win_pos = pos
    s.win_count = 1
    s.quiet = 1 if gyr_norm < p.rest_gyr else 0


@njit(**NJ)
def segment_offsets(p, cal, s, q, tilted):
    """The offsets this motion removes, in its integration frame, at its start orientation
    ``q`` (sec. 3.4.5, 4.1.2). With rest offsets: those learned at rest, or with
    ``tilted`` (tilt_from_rest, offsets learned at this start) recomputed at q's tilt,
    and in the earth frame turned as heading_from_robot turned q. The rest's own
    offsets stay as learned, in the filter's frame: the next rest and motion use them."""
    if p.offset_mode == OFFMODE_MODEL:
        o = offset_model_at(cal.offset_model, s.eul[1], s.eul[0])
        put3(s.seg_off, quat_rotate(q, o) if p.frame == FRAME_EARTH else o)
    elif tilted:
        m, g = _rest_mean_acc(s), s.gravity
        if p.frame == FRAME_EARTH:
            ex, ey, ez = quat_rotate(q, m)
            put3(s.seg_off, (ex, ey, ez - g))
        else:
            put3(s.seg_off, remove_gravity(m, up_in_sensor(q), g))
    elif p.frame == FRAME_EARTH:
        o = get3(s.off_earth)
        put3(s.seg_off, quat_rotate(robot_turn(s), o) if robot_heading_applies(p) else o)
    else:
        put3(s.seg_off, get3(s.off_sensor))


@njit(**INLINE)
def motion_step(p, c, s, wv, ws, dt, acc, gyr, gyr_norm, fq):
    """One MOTION sample: (attitude of the integration, a_rel, the window is quiet).

    The attitude is the running filter's (``fq``: imud.core.filter.motion_attitude)
    with ``orientation_in_motion: filter``, else the gyro's alone (sec. 3.4.3; the
    planar frame always holds roll/pitch and integrates yaw, sec. 4.2.2)."""
    if filter_in_motion(p):
        q, u = fq, up_in_sensor(fq)
    else:
        q, u = propagate(p, s, gyr, dt)
    put4(s.q, q)
    note_turn(s, q)
    r = remove_gravity(acc, u, s.gravity)
    return q, r, window_quiet(p, c, s, wv, ws, acc if p.rest_on_acc else r, gyr_norm)


@njit(**NJ)
def note_turn(s, q):
    """The largest |sin(turn / 2)| since the motion started (the velocity guard's bias term)."""
    q0 = s.motion_q0
    d = q[0] * q0[0] + q[1] * q0[1] + q[2] * q0[2] + q[3] * q0[3]
    sin_half = math.sqrt(max(0.0, 1.0 - d * d))
    if sin_half > s.guard_turn:
        s.guard_turn = sin_half


@njit(**INLINE)
def filter_in_motion(p):
    """The running filter's orientation is also the one in motion (not the gyro's alone)."""
    return p.orientation_in_motion == IN_MOTION_FILTER and p.frame != FRAME_PLANAR


@njit(**NJ)
def propagate(p, s, gyr, dt):
    """Orientation after one gyro sample less the rest's bias (sec. 3.4.3, 4.2.2): (q, up)."""
    w = (gyr[0] - s.gyro_bias[0], gyr[1] - s.gyro_bias[1], gyr[2] - s.gyro_bias[2])
    if p.frame == FRAME_PLANAR:
        s.eul[2] = planar_yaw_step(get3(s.eul), w, dt)
        return quat_from_euler(s.eul[0], s.eul[1], s.eul[2]), up_from_euler(s.eul[0], s.eul[1])
    if p.propagation == PROP_EULER:
        roll, pitch, yaw = euler_step(get3(s.eul), w, dt)
        put3(s.eul, (roll, pitch, yaw))
        return quat_from_euler(roll, pitch, yaw), up_from_euler(roll, pitch)
    q = quat_integrate_gyr(get4(s.q), w, dt)
    return q, up_in_sensor(q)


@njit(**NJ)
def window_quiet(p, c, s, wv, ws, sig, gyr_norm):
    """Push the detection signal; True when the last n samples all lie within epsilon2 (sec. 3.4.1)."""
    kc = s.win_count
    pos = window_push(wv, ws, s.win_prefix, s.win_pos, sig[0], sig[1], sig[2])
    s.win_count = kc + 1
    if p.rest_gyr > 0.0:
        s.quiet = s.quiet + 1 if gyr_norm < p.rest_gyr else 0
    n = c.window
    still = kc + 1 >= n and (p.rest_gyr <= 0.0 or s.quiet >= n)
    if still:
        for k in range(3):
            if window_range(ws, s.win_prefix, pos, k) >= s.epsilon2_now[k]:
                still = False
                break
    if pos == n:
        window_block_done(wv, ws)
        pos = 0
    s.win_pos = pos
    return still


@njit(**NJ)
def velocity_guard(p, c, s, t, still):
    """Whether the motion ends here, after the velocity guard (module doc) had its say."""
    if c.guard_hold <= 0 or not still or s.guard_on == 0:
        return still
    vb = 3.0 * (p.rest_velocity_acc + 2.0 * p.rest_velocity_bias * s.guard_turn) * (t - s.motion_t0)
    v, a, a1 = s.vel, s.guard_acc, s.guard_acc_last
    v2 = v[0] * v[0]
    a2 = a[0] * a[0]
    av = a[0] * v[0]
    lag2 = (a[0] - a1[0]) ** 2
    if p.frame != FRAME_PLANAR:
        v2 += v[1] * v[1] + v[2] * v[2]
        a2 += a[1] * a[1] + a[2] * a[2]
        av += a[1] * v[1] + a[2] * v[2]
        lag2 += (a[1] - a1[1]) ** 2 + (a[2] - a1[2]) ** 2
    # ... or while a steady acceleration above |epsilon2| is braking the speed and will take
    # longer than a window to stop it, |v| / |a| > n / rate (a long gentle braking); a drift
    # builds speed along itself (a.v > 0), and a braking about to stop is the stop itself.
    # Steady: the mean still agrees with the last sample within |epsilon2|; after a hard
    # stop the mean lags the still sensor for several windows and is no braking
    rate2 = s.guard_rate * s.guard_rate
    braking = av < 0.0 and a2 > rate2 and v2 > a2 * c.guard_stop_time2 and lag2 < rate2
    # after a large change of tilt the speed is not evidence of a cruise: a gyro scale
    # error of 0.2 % over 30 deg already leaks ~0.01 m/s^2 of gravity, and it grows with the turn
    ux, uy, uz = up_in_sensor(get4(s.q))
    level = ux * s.guard_up0[0] + uy * s.guard_up0[1] + uz * s.guard_up0[2] > GUARD_COS_TILT
    if level and (v2 > vb * vb or braking) and s.guard_quiet < c.guard_hold:
        s.guard_quiet += 1    # quiet samples held, over the whole motion: the bound that ends it
        return False
    return True


@njit(**NJ)
def motion_end(p, s, segs, n_seg, zvb, t, acc, gyr, fq):
    """MOTION -> REST at this sample, the first rest sample: the segment closes, a rest begins."""
    close_segment(p, s, segs, n_seg, zvb, t)
    u = up_in_sensor(fq)
    r = remove_gravity(acc, u, s.gravity)
    rest_begin(s, t, acc, gyr, acc if p.rest_on_acc else r, u, quat_rotate(fq, acc))
    return fq, r
