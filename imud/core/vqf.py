"""VQF orientation estimation, one sample at a time, in the jitted core.

D. Laidig, T. Seel, "VQF: Highly accurate IMU orientation estimation with
bias estimation and magnetic disturbance rejection", Information Fusion 91
(2023) 187-204, arXiv 2203.17024 (the paper's sections are cited by title).
Written from the paper; the ``vqf`` package (Laidig's C++ and Python) is the
independent implementation it is checked against sample by sample
(tests/core/test_vqf.py).

The decoupled state of the paper's basic filter: the gyro integrates into an
almost-inertial frame I_i (``gyr_quat``, S -> I_i); the accelerometer,
low-passed *in I_i* so that accelerations average out while the sensor turns,
corrects the inclination of I_i (``acc_quat``, I_i -> E_i, a rotation about a
horizontal axis per sample); the magnetometer corrects only the heading
offset ``delta`` of E_i in the ENU frame E. 6D = acc_quat (x) gyr_quat,
9D = qz(delta) (x) 6D; both are sensor -> earth, z up; 9D has y north.
Extensions of the full filter: gyro bias from the inclination correction in
motion and from the low-passed gyro at rest (one Kalman filter with
covariance P), rest detection, magnetic disturbance detection (field norm
and dip vs an accepted reference) and rejection.

Records (``imud.core.vqf_params``): ``p`` VQF_PARAMS, ``c`` VQF_COEFFS, ``s`` VQF_STATE,
each the element of a 1-element structured array (``arr[0]``), passed by
reference: the steps write ``s`` in place and allocate nothing.

Bad input: ``vqf_update`` skips a sensor whose sample is not finite (NaN,
inf, or so large its sum overflows): a non-finite gyro sample is not
integrated (orientation held), a non-finite acc sample is not used for rest
detection, inclination or bias, and the magnetometer is used only when
``has_mag`` and finite. An all-zero acc or mag sample is skipped too (the
package's "no measurement" marker). So a bad sample never reaches the state.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from imud.rotation.scalar import (quat_exp_gyr, quat_mul, quat_renormalize, quat_rotate,
                                  quat_to_matrix)
from imud.core.vqf_params import VQF_STATE
from imud.core.jit import INLINE, NJ

# In this file, helpers that take record sub-arrays are INLINE: as a real
# call each array goes over as seven words and the filter bank step (_lp, 17
# channels a sample) cost ten times its arithmetic (measured). The larger
# steps stay real calls: inlining them too gains ~4 % and doubles compile time.


# --- low-pass filter banks ---------------------------------------------------

@njit(**INLINE)
def _lp_count(n, n0):
    """Inputs seen by a filter bank after one more (saturates at n0 + 1: running)."""
    return n + 1 if n <= n0 else n


@njit(**INLINE)
def _lp_coeffs(b, a):
    return b[0], b[1], b[2], a[0], a[1]


@njit(**NJ)
def _lp_start(zi, k, x, n, n0, b0, b2a2):
    """The averaging start of _lp (a real call: it runs for the first tau seconds only)."""
    total = x if n == 1 else zi[1, k] + x
    mean = total / n
    if n == n0:
        zi[0, k] = mean * (1.0 - b0)
        zi[1, k] = mean * b2a2
    else:
        zi[1, k] = total
    return mean


@njit(**INLINE)
def _lp(zi, k, x, n, n0, f):
    """Channel k of a 2nd-order Butterworth bank (direct form II transposed) after its n-th input.

    ``f`` = (b0, b1, b2, a1, a2). The first n0 outputs are the running mean of
    the inputs (zi[1, k] holds the sum); at the n0-th the state is set to the
    steady state of that mean.
    """
    b0, b1, b2, a1, a2 = f
    if n <= n0:
        return _lp_start(zi, k, x, n, n0, b0, b2 - a2)
    y = b0 * x + zi[0, k]
    zi[0, k] = b1 * x - a1 * y + zi[1, k]
    zi[1, k] = b2 * x - a2 * y
    return y


@njit(**NJ)
def _lp_switch(zi, n, n0, y, b, a):
    """Bumpless change of a running bank's coefficients to (b, a): the state is set to the
    new filter's steady state at the last outputs ``y``.

    A direct-form state belongs to its coefficients: kept across a change it is a
    step input to the new filter, whose transient (measured: 9 deg of inclination
    from a rest decided for 0.3 s during a braking) is larger than anything the
    change was meant to correct. While averaging (n <= n0) the state is the sum of
    the inputs and belongs to no coefficients."""
    if n <= n0:
        return
    for k in range(3):
        zi[0, k] = y[k] * (1.0 - b[0])
        zi[1, k] = y[k] * (b[2] - a[1])


@njit(**INLINE)
def _lp3(zi, n, n0, b, a, out, x, y, z):
    """A 3-channel bank (a vector) after its n-th input: out <- lp(x, y, z); returns |(x, y, z) - out|^2."""
    f = _lp_coeffs(b, a)
    lx, ly, lz = _lp(zi, 0, x, n, n0, f), _lp(zi, 1, y, n, n0, f), _lp(zi, 2, z, n, n0, f)
    out[0], out[1], out[2] = lx, ly, lz
    return (x - lx) ** 2 + (y - ly) ** 2 + (z - lz) ** 2


@njit(**INLINE)
def _finite3(x, y, z):
    """All three finite (a NaN or inf in any, or an overflowing sum, makes v - v NaN)."""
    v = x + y + z
    return v - v == 0.0


@njit(**INLINE)
def _clip(x, lim):
    return min(max(x, -lim), lim)


@njit(**INLINE)
def _wrap_pi(x):
    if x > math.pi:
        return x - 2.0 * math.pi
    if x < -math.pi:
        return x + 2.0 * math.pi
    return x


# --- getters -----------------------------------------------------------------

@njit(**INLINE)
def vqf_quat6d(s):
    """6D orientation S -> E_i (z up, heading from the gyro): acc_quat (x) gyr_quat."""
    a, g = s.acc_quat, s.gyr_quat
    return quat_mul((a[0], a[1], a[2], a[3]), (g[0], g[1], g[2], g[3]))


@njit(**INLINE)
def vqf_heading(s, w, x, y, z):
    """qz(delta) (x) q: a 6D quaternion in the ENU frame E (9D from 6D)."""
    ch, sh = s.delta_half[0], s.delta_half[1]
    return ch * w - sh * z, ch * x - sh * y, ch * y + sh * x, ch * z + sh * w


@njit(**NJ)
def vqf_quat9d(s):
    """9D orientation S -> E (ENU): qz(delta) (x) 6D."""
    w, x, y, z = vqf_quat6d(s)
    return vqf_heading(s, w, x, y, z)


@njit(**NJ)
def vqf_bias_sigma(c, s):
    """Std of the bias estimate in its worst direction, rad/s.

    sqrt of a bound on P's largest eigenvalue (its largest absolute row sum,
    Gershgorin), capped at the initial bias_sigma_init.
    """
    q = s.bias_p
    r0 = abs(q[0, 0]) + abs(q[0, 1]) + abs(q[0, 2])
    r1 = abs(q[0, 1]) + abs(q[1, 1]) + abs(q[1, 2])
    r2 = abs(q[0, 2]) + abs(q[1, 2]) + abs(q[2, 2])
    return math.sqrt(min(max(r0, r1, r2), c.bias_p0))


# --- reset, set ----------------------------------------------------------------

@njit(**NJ)
def vqf_reset(p, c, s):
    """The state of a new filter, in place: identity quaternions, P = bias_p0 I, filters empty."""
    for k in range(4):
        s.gyr_quat[k] = 1.0 if k == 0 else 0.0
        s.acc_quat[k] = s.gyr_quat[k]
    for k in range(3):
        s.bias[k] = 0.0
        s.acc_lp[k] = s.rest_gyr_lp[k] = s.rest_acc_lp[k] = 0.0
        for j in range(3):
            s.bias_p[k, j] = c.bias_p0 if k == j else 0.0
    s.delta = 0.0
    s.delta_half[0], s.delta_half[1] = 1.0, 0.0
    s.rest_detected = False
    s.acc_lp_rest = False
    s.mag_dist_detected = True          # no reference field yet
    s.k_mag_init = 1.0
    s.acc_lp_n = s.bias_lp_n = s.rest_gyr_lp_n = s.rest_acc_lp_n = s.mag_lp_n = 0
    s.rest_dev_sq[0] = s.rest_dev_sq[1] = s.rest_t = 0.0
    s.mag_ref_norm = s.mag_ref_dip = s.mag_undisturbed_t = 0.0
    s.mag_reject_t = p.mag_max_rejection_time
    s.mag_candidate_norm = -1.0         # matches no field: the first sample becomes the candidate
    s.mag_candidate_dip = s.mag_candidate_t = 0.0
    s.mag_norm_dip[0] = s.mag_norm_dip[1] = 0.0


@njit(**NJ)
def vqf_set_bias(s, bx, by, bz, sigma):
    """Set the bias estimate (rad/s, sensor frame), e.g. from a calibration; sigma > 0 (rad/s) sets P = sigma^2 I."""
    s.bias[0], s.bias[1], s.bias[2] = bx, by, bz
    if sigma > 0.0:
        for k in range(3):
            for j in range(3):
                s.bias_p[k, j] = sigma * sigma if k == j else 0.0


def vqf_state(params: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
    """A new 1-element VQF_STATE array, reset."""
    s = np.zeros(1, VQF_STATE)
    vqf_reset(params[0], coeffs[0], s[0])
    return s


# --- gyroscope: rest detection and strapdown integration ----------------------

@njit(**INLINE)
def _rest_gyr(p, c, s, gx, gy, gz):
    """Rest detection, gyro half (paper: rest detection): |gyr - lp(gyr)| and |lp(gyr)| small.

    A low-passed rate beyond bias_clip cannot be a bias, so it is motion too.
    """
    s.rest_gyr_lp_n = _lp_count(s.rest_gyr_lp_n, c.rest_gyr_lp_n0)
    lp = s.rest_gyr_lp
    d2 = _lp3(s.rest_gyr_lp_zi, s.rest_gyr_lp_n, c.rest_gyr_lp_n0, c.rest_gyr_lp_b, c.rest_gyr_lp_a, lp, gx, gy, gz)
    s.rest_dev_sq[0] = d2
    clip = p.bias_clip
    if d2 >= c.rest_th_gyr_sq or abs(lp[0]) > clip or abs(lp[1]) > clip or abs(lp[2]) > clip:
        s.rest_t = 0.0
        s.rest_detected = False


@njit(**NJ)
def vqf_update_gyr(p, c, s, gx, gy, gz, dt):
    """Gyro step (paper: strapdown integration): gyr_quat <- gyr_quat (x) exp((gyr - bias) dt / 2).

    ``dt`` is the sample's own time step (the package integrates every sample with
    gyr_ts; imud passes the device clock's step, which equals it at a steady rate);
    the filters keep the nominal coefficients."""
    if p.rest_bias_est or p.mag_dist_rejection:
        _rest_gyr(p, c, s, gx, gy, gz)
    q, b = s.gyr_quat, s.bias
    # renormalising the old q (not the product) keeps the norm from drifting and
    # runs while the step waits for the bias: the sample-to-sample chain is shorter
    q0 = quat_renormalize((q[0], q[1], q[2], q[3]))
    q[0], q[1], q[2], q[3] = quat_mul(q0, quat_exp_gyr((gx - b[0], gy - b[1], gz - b[2]), dt))


# --- accelerometer: rest detection, inclination correction, bias -------------

@njit(**INLINE)
def _rest_acc(p, c, s, ax, ay, az):
    """Rest detection, acc half: |acc - lp(acc)| below threshold for rest_min_t means rest."""
    s.rest_acc_lp_n = _lp_count(s.rest_acc_lp_n, c.rest_acc_lp_n0)
    d2 = _lp3(s.rest_acc_lp_zi, s.rest_acc_lp_n, c.rest_acc_lp_n0, c.rest_acc_lp_b, c.rest_acc_lp_a,
              s.rest_acc_lp, ax, ay, az)
    s.rest_dev_sq[1] = d2
    if d2 >= c.rest_th_acc_sq:
        s.rest_t = 0.0
        s.rest_detected = False
    else:
        s.rest_t += c.acc_ts
        if s.rest_t >= p.rest_min_t:
            s.rest_detected = True


@njit(**INLINE)
def _inclination(c, s, ax, ay, az, at_rest):
    """Inclination correction (paper: accelerometer update).

    The specific force is rotated into I_i and low-passed there (tau_acc; at
    rest tau_acc_rest, imud's extension: vqf_update_acc),
    brought into E_i and normalised; acc_quat turns it onto +z by the
    shortest rotation, about a horizontal axis. Returns that direction's x, y
    in E_i before the correction (the motion bias estimation's measurement).
    """
    g = s.gyr_quat
    ix, iy, iz = quat_rotate((g[0], g[1], g[2], g[3]), (ax, ay, az))
    s.acc_lp_n = _lp_count(s.acc_lp_n, c.acc_lp_n0)
    lp = s.acc_lp
    if at_rest != s.acc_lp_rest:
        _lp_switch(s.acc_lp_zi, s.acc_lp_n, c.acc_lp_n0, lp,
                   c.acc_lp_rest_b if at_rest else c.acc_lp_b, c.acc_lp_rest_a if at_rest else c.acc_lp_a)
        s.acc_lp_rest = at_rest
    if at_rest:
        _lp3(s.acc_lp_zi, s.acc_lp_n, c.acc_lp_n0, c.acc_lp_rest_b, c.acc_lp_rest_a, lp, ix, iy, iz)
    else:
        _lp3(s.acc_lp_zi, s.acc_lp_n, c.acc_lp_n0, c.acc_lp_b, c.acc_lp_a, lp, ix, iy, iz)
    lx, ly, lz = lp[0], lp[1], lp[2]
    q = s.acc_quat
    qa = quat_renormalize((q[0], q[1], q[2], q[3]))   # as in vqf_update_gyr
    ex, ey, ez = quat_rotate(qa, (lx, ly, lz))
    norm = math.sqrt(ex * ex + ey * ey + ez * ez)
    if norm == 0.0:
        return 0.0, 0.0
    # the shortest rotation of e onto +z, [norm + ez, ey, -ex, 0] / sqrt(2 norm (norm + ez)),
    # is [cos(h), sin(h) axis] with cos(h) = sqrt((1 + ez / norm) / 2): one sqrt, one division
    t = norm + ez
    if t > 2e-12 * norm:                # cos(h) > 1e-6
        f = 1.0 / math.sqrt(2.0 * norm * t)
        w, x, y, z = quat_mul((t * f, ey * f, -ex * f, 0.0), qa)
    else:                               # e points down: a half turn about x
        w, x, y, z = quat_mul((0.0, 1.0, 0.0, 0.0), qa)
    q[0], q[1], q[2], q[3] = w, x, y, z
    return ex / norm, ey / norm


@njit(**INLINE)
def _rot_of(q):
    """R(q) as a row-major 9-tuple (quat_to_matrix's rows, flattened); of the 6D quaternion,
    S -> E_i."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = quat_to_matrix(q)
    return r00, r01, r02, r10, r11, r12, r20, r21, r22


@njit(**INLINE)
def _rotation_lp(c, s, r):
    """R = R(6D) and the x, y of R b_hat, both low-passed like the acc (tau_acc).

    The paper's motion bias measurement compares the inclination correction
    with the bias as the filtered acc saw it: through the same filter.
    """
    b = s.bias
    rb0 = r[0] * b[0] + r[1] * b[1] + r[2] * b[2]
    rb1 = r[3] * b[0] + r[4] * b[1] + r[5] * b[2]
    n, n0 = _lp_count(s.bias_lp_n, c.acc_lp_n0), c.acc_lp_n0
    s.bias_lp_n = n
    zi, zb, f = s.bias_r_lp_zi, s.bias_rb_lp_zi, _lp_coeffs(c.acc_lp_b, c.acc_lp_a)
    r = (_lp(zi, 0, r[0], n, n0, f), _lp(zi, 1, r[1], n, n0, f), _lp(zi, 2, r[2], n, n0, f),
         _lp(zi, 3, r[3], n, n0, f), _lp(zi, 4, r[4], n, n0, f), _lp(zi, 5, r[5], n, n0, f),
         _lp(zi, 6, r[6], n, n0, f), _lp(zi, 7, r[7], n, n0, f), _lp(zi, 8, r[8], n, n0, f))
    return r, _lp(zb, 0, rb0, n, n0, f), _lp(zb, 1, rb1, n, n0, f)


@njit(**INLINE)
def _bias_predict(c, s):
    """Bias Kalman filter, time update: P <- P + V on the diagonal while below the initial P0."""
    for k in range(3):
        if s.bias_p[k, k] < c.bias_p0:
            s.bias_p[k, k] += c.bias_v


@njit(**INLINE)
def _sym_inverse(s00, s01, s02, s11, s12, s22):
    """Inverse of a symmetric 3x3 matrix by its cofactors: upper triangle (00, 01, 02, 11, 12, 22)."""
    i00, i01, i02 = s11 * s22 - s12 * s12, s02 * s12 - s01 * s22, s01 * s12 - s02 * s11
    i11, i12, i22 = s00 * s22 - s02 * s02, s01 * s02 - s00 * s12, s00 * s11 - s01 * s01
    d = 1.0 / (s00 * i00 + s01 * i01 + s02 * i02)
    return i00 * d, i01 * d, i02 * d, i11 * d, i12 * d, i22 * d


@njit(**INLINE)
def _bias_correct_rest(p, s, e0, e1, e2, w):
    """Bias measurement update at rest: y = lp(gyr), R = I, W = w I.

    K = P (P + w I)^-1 is symmetric (P and P + w I commute), and
    P - K P = w K exactly; b_hat += K e, clipped to bias_clip.
    """
    lim = p.bias_clip
    e0, e1, e2 = _clip(e0, lim), _clip(e1, lim), _clip(e2, lim)
    q, b = s.bias_p, s.bias
    p00, p01, p02, p11, p12, p22 = q[0, 0], q[0, 1], q[0, 2], q[1, 1], q[1, 2], q[2, 2]
    i00, i01, i02, i11, i12, i22 = _sym_inverse(p00 + w, p01, p02, p11 + w, p12, p22 + w)
    k00 = p00 * i00 + p01 * i01 + p02 * i02
    k01 = p00 * i01 + p01 * i11 + p02 * i12
    k02 = p00 * i02 + p01 * i12 + p02 * i22
    k11 = p01 * i01 + p11 * i11 + p12 * i12
    k12 = p01 * i02 + p11 * i12 + p12 * i22
    k22 = p02 * i02 + p12 * i12 + p22 * i22
    b[0] = _clip(b[0] + k00 * e0 + k01 * e1 + k02 * e2, lim)
    b[1] = _clip(b[1] + k01 * e0 + k11 * e1 + k12 * e2, lim)
    b[2] = _clip(b[2] + k02 * e0 + k12 * e1 + k22 * e2, lim)
    q[0, 0], q[1, 1], q[2, 2] = w * k00, w * k11, w * k22
    q[0, 1] = q[1, 0] = w * k01
    q[0, 2] = q[2, 0] = w * k02
    q[1, 2] = q[2, 1] = w * k12


@njit(**INLINE)
def _p_rt(q, r):
    """M = P R^T for the symmetric P ``q`` and R a row-major 9-tuple: row-major 9-tuple."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    p00, p01, p02, p11, p12, p22 = q[0, 0], q[0, 1], q[0, 2], q[1, 1], q[1, 2], q[2, 2]
    return (p00 * r00 + p01 * r01 + p02 * r02, p00 * r10 + p01 * r11 + p02 * r12, p00 * r20 + p01 * r21 + p02 * r22,
            p01 * r00 + p11 * r01 + p12 * r02, p01 * r10 + p11 * r11 + p12 * r12, p01 * r20 + p11 * r21 + p12 * r22,
            p02 * r00 + p12 * r01 + p22 * r02, p02 * r10 + p12 * r11 + p22 * r12, p02 * r20 + p12 * r21 + p22 * r22)


@njit(**INLINE)
def _gain(m, r, w0, w1, w2):
    """Kalman gain K = M S^-1, S = R M + W (symmetric): row-major 9-tuple."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    i00, i01, i02, i11, i12, i22 = _sym_inverse(
        r00 * m00 + r01 * m10 + r02 * m20 + w0, r00 * m01 + r01 * m11 + r02 * m21, r00 * m02 + r01 * m12 + r02 * m22,
        r10 * m01 + r11 * m11 + r12 * m21 + w1, r10 * m02 + r11 * m12 + r12 * m22, r20 * m02 + r21 * m12 + r22 * m22 + w2)
    return (m00 * i00 + m01 * i01 + m02 * i02, m00 * i01 + m01 * i11 + m02 * i12, m00 * i02 + m01 * i12 + m02 * i22,
            m10 * i00 + m11 * i01 + m12 * i02, m10 * i01 + m11 * i11 + m12 * i12, m10 * i02 + m11 * i12 + m12 * i22,
            m20 * i00 + m21 * i01 + m22 * i02, m20 * i01 + m21 * i11 + m22 * i12, m20 * i02 + m21 * i12 + m22 * i22)


@njit(**INLINE)
def _bias_correct_motion(p, c, s, r, e0, e1, e2):
    """Bias measurement update in motion: y - R b_hat = e, W = diag(w, w, w_vertical).

    b_hat += K e, P -= K R P = K M^T (P symmetric, so P stays symmetric).
    The error and the estimate are clipped to bias_clip per axis (this also
    bounds the harm of the large first inclination corrections).
    """
    lim = p.bias_clip
    e0, e1, e2 = _clip(e0, lim), _clip(e1, lim), _clip(e2, lim)
    m = _p_rt(s.bias_p, r)
    k00, k01, k02, k10, k11, k12, k20, k21, k22 = _gain(m, r, c.bias_motion_w, c.bias_motion_w, c.bias_vertical_w)
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    b, q = s.bias, s.bias_p
    b[0] = _clip(b[0] + (k00 * e0 + k01 * e1 + k02 * e2), lim)
    b[1] = _clip(b[1] + (k10 * e0 + k11 * e1 + k12 * e2), lim)
    b[2] = _clip(b[2] + (k20 * e0 + k21 * e1 + k22 * e2), lim)
    q[0, 0] -= k00 * m00 + k01 * m01 + k02 * m02
    q[1, 1] -= k10 * m10 + k11 * m11 + k12 * m12
    q[2, 2] -= k20 * m20 + k21 * m21 + k22 * m22
    q[0, 1] = q[1, 0] = q[0, 1] - (k00 * m10 + k01 * m11 + k02 * m12)
    q[0, 2] = q[2, 0] = q[0, 2] - (k00 * m20 + k01 * m21 + k02 * m22)
    q[1, 2] = q[2, 1] = q[1, 2] - (k10 * m20 + k11 * m21 + k12 * m22)


@njit(**INLINE)
def _bias_step(p, c, s, r, ex, ey):
    """Gyro bias estimation (paper: bias estimation in motion and at rest), one Kalman filter.

    At rest the measurement is the rest-filtered gyro. In motion it is the
    rate the inclination correction implies: the E_i acc direction's tilt per
    acc_ts, about -x: -ey and y: ex, against lp(R) b_hat; the vertical axis
    is unobservable and weighs 1/vertical factor less. ``r`` is R(6D).
    """
    r, rb0, rb1 = _rotation_lp(c, s, r)
    _bias_predict(c, s)
    b = s.bias
    if s.rest_detected and p.rest_bias_est:
        g = s.rest_gyr_lp
        _bias_correct_rest(p, s, g[0] - b[0], g[1] - b[1], g[2] - b[2], c.bias_rest_w)
    elif p.motion_bias_est:
        e0 = -ey * c.inv_acc_ts + rb0 - (r[0] * b[0] + r[1] * b[1] + r[2] * b[2])
        e1 = ex * c.inv_acc_ts + rb1 - (r[3] * b[0] + r[4] * b[1] + r[5] * b[2])
        e2 = -(r[6] * b[0] + r[7] * b[1] + r[8] * b[2])
        _bias_correct_motion(p, c, s, r, e0, e1, e2)


@njit(**NJ)
def vqf_update_acc(p, c, s, ax, ay, az, at_rest=False):
    """Accelerometer step: rest detection, inclination correction, bias estimation. Call after the gyro step.

    ``at_rest`` (imud's extension): the caller knows the sensor rests, so the
    specific force is gravity itself and the inclination low-pass may be short
    (tau_acc_rest, when > 0): it converges in a fraction of a second instead
    of tau_acc, e.g. after a motion whose accelerations pulled it. Returns
    the 6D quaternion and R(6D) after the step (row-major 9-tuple), for the
    mag step and the caller to reuse.
    """
    if ax == 0.0 and ay == 0.0 and az == 0.0:
        q6 = vqf_quat6d(s)
        return q6, _rot_of(q6)
    if p.rest_bias_est:
        _rest_acc(p, c, s, ax, ay, az)
    ex, ey = _inclination(c, s, ax, ay, az, at_rest and p.tau_acc_rest > 0.0)
    q6 = vqf_quat6d(s)
    r = _rot_of(q6)
    if p.motion_bias_est or p.rest_bias_est:
        _bias_step(p, c, s, r, ex, ey)
    return q6, r


# --- magnetometer: disturbance detection, heading correction ------------------

@njit(**INLINE)
def _mag_reference(p, c, s, norm, dip):
    """Disturbance detection: the field matches the reference (norm within mag_norm_th, dip within mag_dip_th).

    After mag_min_undisturbed_time of matching the field is trusted and the
    reference follows it slowly (mag_ref_tau); one mismatch marks a disturbance.
    """
    if abs(norm - s.mag_ref_norm) < p.mag_norm_th * s.mag_ref_norm and abs(dip - s.mag_ref_dip) < p.mag_dip_th:
        s.mag_undisturbed_t += c.mag_ts
        if s.mag_undisturbed_t >= p.mag_min_undisturbed_time:
            s.mag_dist_detected = False
            s.mag_ref_norm += c.k_mag_ref * (norm - s.mag_ref_norm)
            s.mag_ref_dip += c.k_mag_ref * (dip - s.mag_ref_dip)
    else:
        s.mag_undisturbed_t = 0.0
        s.mag_dist_detected = True


@njit(**INLINE)
def _mag_candidate(p, c, s, norm, dip):
    """New field acceptance: a field that stays steady while the sensor turns becomes the reference.

    A homogeneous field keeps norm and dip while the sensor rotates, a local
    disturbance does not; so the steady time only counts while |lp(gyr)| >=
    mag_new_min_gyr, and mag_new_time of it (mag_new_first_time without any
    reference) replaces the reference.
    """
    if abs(norm - s.mag_candidate_norm) < p.mag_norm_th * s.mag_candidate_norm \
            and abs(dip - s.mag_candidate_dip) < p.mag_dip_th:
        g = s.rest_gyr_lp
        if g[0] * g[0] + g[1] * g[1] + g[2] * g[2] >= c.mag_new_min_gyr_sq:
            s.mag_candidate_t += c.mag_ts
        s.mag_candidate_norm += c.k_mag_ref * (norm - s.mag_candidate_norm)
        s.mag_candidate_dip += c.k_mag_ref * (dip - s.mag_candidate_dip)
        if s.mag_dist_detected and (s.mag_candidate_t >= p.mag_new_time or (
                s.mag_ref_norm == 0.0 and s.mag_candidate_t >= p.mag_new_first_time)):
            s.mag_ref_norm = s.mag_candidate_norm
            s.mag_ref_dip = s.mag_candidate_dip
            s.mag_dist_detected = False
            s.mag_undisturbed_t = p.mag_min_undisturbed_time
    else:
        s.mag_candidate_t = 0.0
        s.mag_candidate_norm = norm
        s.mag_candidate_dip = dip


@njit(**INLINE)
def _mag_disturbance(p, c, s, hx, hy, hz):
    """Norm and dip of the field h (in E_i), low-passed (mag_current_tau), against reference and candidate."""
    norm = math.sqrt(hx * hx + hy * hy + hz * hz)
    dip = -math.asin(min(max(hz / norm, -1.0), 1.0))   # > 0: the field points down
    if p.mag_current_tau > 0.0:
        n, n0 = _lp_count(s.mag_lp_n, c.mag_lp_n0), c.mag_lp_n0
        s.mag_lp_n = n
        f = _lp_coeffs(c.mag_lp_b, c.mag_lp_a)
        norm, dip = _lp(s.mag_lp_zi, 0, norm, n, n0, f), _lp(s.mag_lp_zi, 1, dip, n, n0, f)
    s.mag_norm_dip[0], s.mag_norm_dip[1] = norm, dip
    _mag_reference(p, c, s, norm, dip)
    _mag_candidate(p, c, s, norm, dip)


@njit(**INLINE)
def _heading_gain(p, c, s):
    """Gain of this sample's heading correction (paper: magnetic disturbance rejection).

    k_mag; while disturbed 0 for at most mag_max_rejection_time (a budget that
    refills mag_rejection_factor times faster when undisturbed), then
    k_mag / mag_rejection_factor. At the start at least 1/N for the N-th
    sample until N mag_ts > tau_mag, so the heading converges at once.
    """
    k = c.k_mag
    if p.mag_dist_rejection:
        if s.mag_dist_detected:
            if s.mag_reject_t <= p.mag_max_rejection_time:
                s.mag_reject_t += c.mag_ts
                k = 0.0
            else:
                k /= p.mag_rejection_factor
        else:
            s.mag_reject_t = max(s.mag_reject_t - p.mag_rejection_factor * c.mag_ts, 0.0)
    if s.k_mag_init != 0.0:
        k = max(k, s.k_mag_init)
        s.k_mag_init = s.k_mag_init / (s.k_mag_init + 1.0)   # 1, 1/2, 1/3, ...
        if s.k_mag_init * p.tau_mag < c.mag_ts:
            s.k_mag_init = 0.0
    return k


@njit(**INLINE)
def _turn_heading(s, angle):
    """delta += angle, wrapped to [-pi, pi]; delta_half turned along (no trig for small angles)."""
    d = s.delta + angle
    s.delta = _wrap_pi(d)
    h = s.delta_half
    cw, _, _, sw = quat_exp_gyr((0.0, 0.0, angle), 1.0)     # qz(angle)
    hw, hz, _, _ = quat_renormalize((h[0] * cw - h[1] * sw, h[1] * cw + h[0] * sw, 0.0, 0.0))
    if s.delta != d:                    # wrapped by 2 pi: the half angle by pi
        hw, hz = -hw, -hz
    h[0], h[1] = hw, hz


@njit(**INLINE)
def _mag_step(p, c, s, r, mx, my, mz):
    """The mag step with R(6D) ``r`` given (see vqf_update_mag)."""
    if mx == 0.0 and my == 0.0 and mz == 0.0:
        return
    hx = r[0] * mx + r[1] * my + r[2] * mz
    hy = r[3] * mx + r[4] * my + r[5] * mz
    hz = r[6] * mx + r[7] * my + r[8] * mz
    if p.mag_dist_rejection:
        _mag_disturbance(p, c, s, hx, hy, hz)
    k = _heading_gain(p, c, s)
    if k != 0.0:
        _turn_heading(s, k * _wrap_pi(math.atan2(hx, hy) - s.delta))


@njit(**NJ)
def vqf_update_mag(p, c, s, mx, my, mz):
    """Magnetometer step (paper: magnetometer update): heading only. Call after the acc step.

    The field in E_i, h = R(6D) m, has heading atan2(h_x, h_y) from north
    (ENU: x east, y north); delta, the heading offset of E_i, follows it by a
    first-order filter with the gain of ``_heading_gain``. Inclination is untouched.
    """
    _mag_step(p, c, s, _rot_of(vqf_quat6d(s)), mx, my, mz)


# --- one sample, many samples -------------------------------------------------

@njit(**NJ)
def vqf_update(p, c, s, gx, gy, gz, ax, ay, az, mx, my, mz, has_mag, dt, at_rest=False):
    """One sample (gyr rad/s, acc m/s^2, mag any unit; sensor frame) after a time step dt (s):
    gyro, acc (``at_rest``: vqf_update_acc), then mag step.

    A sensor whose values are not all finite is skipped; mag only with ``has_mag``.
    Returns the 6D quaternion after the sample (the mag step turns only the heading
    offset, so with ``vqf_heading`` it gives 9D too) without computing it again.
    """
    if _finite3(gx, gy, gz):
        vqf_update_gyr(p, c, s, gx, gy, gz, dt)
    if _finite3(ax, ay, az):
        q6, r = vqf_update_acc(p, c, s, ax, ay, az, at_rest)
    else:
        q6 = vqf_quat6d(s)
        r = _rot_of(q6)
    if has_mag and _finite3(mx, my, mz):
        _mag_step(p, c, s, r, mx, my, mz)
    return q6


@njit(**NJ)
def vqf_batch(p, c, s, gyr, acc, mag, q6, q9, delta, bias, sigma, rest, mag_dist):
    """vqf_update over rows of (N, 3) gyr, acc and mag, continuing from ``s``; writes row i after sample i.

    6D: ``mag`` has 0 rows (q9, delta, mag_dist may too). A mag row with a NaN
    is a sample without a magnetometer reading.
    """
    use_mag = mag.shape[0] > 0
    for i in range(gyr.shape[0]):
        mx, my, mz = (mag[i, 0], mag[i, 1], mag[i, 2]) if use_mag else (0.0, 0.0, 0.0)
        w, x, y, z = vqf_update(p, c, s, gyr[i, 0], gyr[i, 1], gyr[i, 2], acc[i, 0], acc[i, 1], acc[i, 2],
                                mx, my, mz, use_mag, c.gyr_ts)
        q6[i, 0], q6[i, 1], q6[i, 2], q6[i, 3] = w, x, y, z
        if use_mag:
            q9[i, 0], q9[i, 1], q9[i, 2], q9[i, 3] = vqf_heading(s, w, x, y, z)
            delta[i] = s.delta
            mag_dist[i] = s.mag_dist_detected
        bias[i, 0], bias[i, 1], bias[i, 2] = s.bias[0], s.bias[1], s.bias[2]
        sigma[i] = vqf_bias_sigma(c, s)
        rest[i] = s.rest_detected


def vqf_run(params: np.ndarray, coeffs: np.ndarray, state: np.ndarray, gyr, acc, mag=None) -> dict:
    """``vqf_batch`` on whole arrays, outputs allocated: a dict like the package's updateBatch.

    Keys: quat6d (N, 4), bias (N, 3) rad/s, bias_sigma (N,) rad/s, rest (N,);
    with ``mag`` also quat9d (N, 4), delta (N,) rad, mag_dist (N,).
    """
    gyr = np.ascontiguousarray(gyr, np.float64)
    acc = np.ascontiguousarray(acc, np.float64)
    n = gyr.shape[0]
    if gyr.shape != (n, 3) or acc.shape != (n, 3):
        raise ValueError(f"gyr and acc must both be (N, 3), got {gyr.shape} and {acc.shape}")
    n9 = 0 if mag is None else n
    mag = np.empty((0, 3)) if mag is None else np.ascontiguousarray(mag, np.float64)
    if mag.shape != (n9, 3):
        raise ValueError(f"mag must be (N, 3) like gyr, got {mag.shape}")
    out = {"quat6d": np.empty((n, 4)), "quat9d": np.empty((n9, 4)), "delta": np.empty(n9),
           "bias": np.empty((n, 3)), "bias_sigma": np.empty(n), "rest": np.empty(n, np.bool_),
           "mag_dist": np.empty(n9, np.bool_)}
    vqf_batch(params[0], coeffs[0], state[0], gyr, acc, mag, out["quat6d"], out["quat9d"], out["delta"],
              out["bias"], out["bias_sigma"], out["rest"], out["mag_dist"])
    if n9 == 0:
        for key in ("quat9d", "delta", "mag_dist"):
            del out[key]
    return out
