"""The continuously running orientation filter of the pipeline: VQF or Madgwick.

``estimator: vqf`` (Laidig & Seel 2023, imud/core/vqf.py): one VQF update per
sample (gyro with the sample's own time step, accelerometer, magnetometer when
the sample has a reading and the filter is not 6D); its 9D quaternion (6D with
``filter: 6d``) is the filter's orientation. VQF starts itself (its filters
average their first inputs), so the first sample is an ordinary update.

Beyond VQF, at rest (``vqf_tau_acc_rest``): while imud's rest/motion machine
and VQF's own rest detection both say the sensor rests, the specific force
is gravity itself, so the inclination low-pass needs only to average noise:
it runs with tau_acc_rest instead of tau_acc, and an inclination a motion
pulled away converges within a fraction of a second instead of several
seconds, so the inclination the next motion starts from is the one the
rest's offsets were learned with (sec. 3.4.5 assumes one attitude per rest).
The change of coefficients is bumpless (imud.core.vqf._lp_switch): a filter
state kept across it tilted the fake demo by 9 deg after a wrong 0.3 s rest.
Measured (docs/soak.md): without it the soak with the thesis's orientation-
dependent offsets fails (rests after the fast Volksbot drive never detected,
|v| 2.3 m/s of 0.71: VQF's inclination is still settling from the drive when
the next one starts). Its cost, on BROAD's nine: dead reckoning at 5 s 38 %
with it, 34 % without, in every leave-one-trial-out fold (tools/loto.py), as
the fast filter also takes in the first samples of a motion before the
machine sees it start; orientation identical. Kept for the machine's sake:
a rest that settles the inclination is what lets every motion start clean.

Beyond VQF, for dead reckoning (``motion_attitude``, ``vqf_motion_hold``):
the orientation published is VQF's at all times, but for up to
vqf_motion_hold s after each start from rest gravity removal and integration
use the gyro alone (sec. 3.4.3, quaternion integration), from VQF's
orientation at the start and with the gyro bias VQF estimated by then
(``tilt_from_rest`` does not apply: it is for the gyro-only orientation of
``orientation_in_motion: gyro``). Neither VQF's accelerometer corrections nor
its motion bias estimate, both pulled by the motion's own accelerations, enter
the attitude of those first seconds.
VQF's correction assumes linear accelerations average out over tau_acc; from
rest they have not yet: their mean since the start is v(t)/t, which for a
short strongly accelerated move (the thesis's KUKA moves, sec. 4.1) tilts the
estimate and leaks gravity into the integrated acceleration, while the
inclination converged at rest, so the gyro alone is the better witness for
those first seconds (the thesis's sec. 3.4.3 argument), until the sensor's
tilt has changed by 30 deg (HOLD_COS_TILT) or vqf_motion_hold has passed.
Sustained accelerations (a turn at constant speed: the fake Volksbot's 14 s
circle) never average out in tau_acc, so the hold lasts as long as the gyro
keeps the tilt: 30 s, in which the gyro bias estimated at rest wanders by
about 4e-5 rad/s for a 1044_0 (its random walk, 7.3e-6 rad/s/sqrt(s)), 0.03
deg of tilt. After it the attitude is VQF's again.

``estimator: madgwick`` (sec. 2.3): it starts from the first good sample
(acc, and the field when there is one) and takes one Madgwick step per sample
after that: 9D when the sample has a field reading and the filter is not 6D,
else 6D. A 9D filter that started without a field reading takes its heading
from the first one.
"""

from __future__ import annotations

import math

from numba import njit

from imud.core.madgwick import (from_enu, initial_from_acc, initial_from_acc_mag, to_enu,
                                update_imu, update_marg)
from imud.core.motion import filter_in_motion
from imud.core.records import EST_VQF, FILTER_6D
from imud.core.vec import get3, get4, put3, put4
from imud.rotation.scalar import nlerp, quat_integrate_gyr, up_in_sensor
from imud.core.vqf import vqf_heading, vqf_update
from imud.core.jit import INLINE, NJ

# the hold ends once the tilt has changed this much since the start: the gyro's scale and
# alignment errors act on the inclination through tilt changes (0.2 % over 30 deg already
# errs by 0.06 deg), while a turn about the vertical leaves it alone
HOLD_COS_TILT = math.cos(math.radians(30.0))
REST_PULL = 1.0   # s: at rest the held attitude follows VQF's with this time constant


@njit(**INLINE)
def uses_mag(p, mag, flags_no_mag):
    """True when this sample's field reading goes into the filter."""
    return (p.filter != FILTER_6D and not flags_no_mag
            and (mag[0] != 0.0 or mag[1] != 0.0 or mag[2] != 0.0))


@njit(**NJ)
def filter_start(p, s, vp, vc, vs, acc, gyr, mag, use_mag):
    """The filter's first orientation, from the first good sample: sensor -> ENU."""
    if p.estimator == EST_VQF:
        return vqf_step(p, s, vp, vc, vs, 0.0, acc, gyr, mag, use_mag, vc.gyr_ts)
    if use_mag:
        qe = initial_from_acc_mag(acc, mag)
        s.mag_pending = 0
        s.n_mag_updates += 1
    else:
        qe = initial_from_acc(acc)
        s.mag_pending = 1 if p.filter != FILTER_6D else 0
    put4(s.qf, from_enu(qe))
    return to_enu(get4(s.qf))


@njit(**INLINE)
def filter_step(p, s, vp, vc, vs, t, acc, gyr, mag, use_mag, dt):
    """One step of the running filter after a time step ``dt``: its orientation, sensor -> ENU."""
    if p.estimator == EST_VQF:
        return vqf_step(p, s, vp, vc, vs, t, acc, gyr, mag, use_mag, dt)
    madgwick_step(p, s, acc, gyr, mag, use_mag, dt)
    return to_enu(get4(s.qf))


@njit(**INLINE)
def vqf_step(p, s, vp, vc, vs, t, acc, gyr, mag, use_mag, dt):
    """One VQF update (gyro, accelerometer, magnetometer when it has a reading): its 9D
    orientation (6D with ``filter: 6d``), sensor -> ENU, from the update's own 6D product."""
    if use_mag:
        s.n_mag_updates += 1
    at_rest = s.moving == 0 and vs.rest_detected   # imud's machine and VQF's own both say rest
    w, x, y, z = vqf_update(vp, vc, vs, gyr[0], gyr[1], gyr[2], acc[0], acc[1], acc[2],
                            mag[0], mag[1], mag[2], use_mag, dt, at_rest)
    if p.filter == FILTER_6D:
        return w, x, y, z
    return vqf_heading(vs, w, x, y, z)


@njit(**NJ)
def madgwick_step(p, s, acc, gyr, mag, use_mag, dt):
    """One Madgwick step (6D or 9D) of the filter quaternion ``s.qf``."""
    qf = get4(s.qf)
    if use_mag:
        s.n_mag_updates += 1
        if s.mag_pending != 0:
            # first field reading of a 9D filter that started without one
            qf = from_enu(initial_from_acc_mag(acc, mag))
            s.mag_pending = 0
        else:
            qf = update_marg(qf, gyr, acc, mag, p.beta, dt)
    else:
        qf = update_imu(qf, gyr, acc, p.beta, dt)
    put4(s.qf, qf)


@njit(**INLINE)
def motion_attitude(p, s, vs, t, dt, gyr, fq):
    """The attitude gravity removal and integration use in motion (module doc): for up to
    vqf_motion_hold s after a start the gyro alone from VQF's orientation and gyro bias
    at the start, then VQF's own (with the offsets that go with it). Only where the filter's
    orientation is the motion's (filter_in_motion): elsewhere nothing would read it."""
    if p.estimator != EST_VQF or not filter_in_motion(p):
        return fq
    if s.moving == 0:
        # at rest: the gyro's attitude drawn to VQF's with REST_PULL, so the next motion starts
        # from VQF's settled inclination, not from the pull of the motion's first samples
        # (the detector needs a few samples to see a start; VQF's rest low-pass sees them at once)
        put3(s.att_bias, get3(vs.bias))
        b = s.att_bias
        att = quat_integrate_gyr(get4(s.att_q), (gyr[0] - b[0], gyr[1] - b[1], gyr[2] - b[2]), dt)
        put4(s.att_q, nlerp(att, fq, min(1.0, dt / REST_PULL)) if s.holding else fq)
        s.holding = 1
        return fq
    if s.holding == 0:
        return fq
    if t - s.motion_t0 >= p.vqf_motion_hold:
        release(s)
        return fq
    b = s.att_bias
    held = quat_integrate_gyr(get4(s.att_q), (gyr[0] - b[0], gyr[1] - b[1], gyr[2] - b[2]), dt)
    put4(s.att_q, held)
    ux, uy, uz = up_in_sensor(held)
    u0 = s.guard_up0
    if ux * u0[0] + uy * u0[1] + uz * u0[2] < HOLD_COS_TILT:
        release(s)
        return fq
    return held


@njit(**NJ)
def release(s):
    """The hold ends in this motion: VQF's own attitude from here on. The rest's offsets
    were learned with VQF's attitude (the hold starts from it), so they stay."""
    s.holding = 0
