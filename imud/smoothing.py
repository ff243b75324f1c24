"""The offline smoother of ``imud replay --smooth``: attitude, velocity and position from the
whole recording (issue 12, point 4). Non-causal: a value at sample i uses samples after i.

The causal core publishes at sample i what samples 0..i say. A recording also
knows how each motion ended: at rest again. The smoother uses both ends of
every motion of the core's own segmentation (its ``state`` column, so the
smoothed track has the segments the user sees) and writes columns of its own
(``schema.SMOOTH_COLS``); the core's columns are left as they are.

1. **Attitude, forward and backward.** The core's VQF (imud/core/vqf.py, the
   paper's filter with the core's VQF parameters, each sample with its own
   time step) runs over the samples, and over the time-reversed samples (order
   reversed, gyro negated: a motion played backwards has the opposite angular
   velocity and the same specific force and field; a rate is the mean over
   the step before its sample, so the reversed pass steps from sample i to
   i - 1 with sample i's rate, ``backwards``). The two passes are fused
   as a two-filter smoother (D. C. Fraser, J. E. Potter, "The optimum linear
   smoother as a combination of two optimum linear filters", IEEE TAC 14(4),
   1969): each pass weighted by the inverse of its error variance, their errors
   taken as independent. The variance model is VQF's own dynamics: at rest a
   pass's inclination is gravity's, and in motion its error approaches the
   steady state that the accelerations and the gyro set with the
   accelerometer time constant tau_acc, so a pass a seconds after its last
   rest (in its own direction of time; a pass that has not rested yet: since
   its start) has P(a) = 1 - exp(-a / tau_acc), relative to that steady state.
   Weights w_f = P_b / (P_f + P_b) (1/2 at rest, 1 at a motion's start, 0 at
   its end), q = nlerp(q_f, q_b, 1 - w_f) (rotation.scalar.nlerp: the step from
   q_f towards q_b; the passes differ by a degree or so: nlerp and slerp agree
   to second order).
   **Per motion, the gyro alone where it is the better witness.** VQF's
   inclination follows the specific force low-passed with tau_acc, so a
   sustained acceleration (a robot's move of a few seconds) tilts both passes
   (the causal core holds the rest's attitude by the gyro for that reason,
   imud/core/filter.py). For each motion between two rests the gyro alone
   (less the rest's mean rate, the sensor being still there) runs forward
   from the rest before and backward from the rest after; at a rest the
   attitude is the inclination of the rest's mean specific force with VQF's
   heading (the smoother knows the whole rest; VQF's passes have not
   converged on a short one). The gyro passes are fused with the variance of
   a gyro bias error, growing as the square of the time from each pass's
   rest: w = (T - t)^2 / (t^2 + (T - t)^2). Which attitude a motion takes is
   decided by the two expected errors, both observable and in radians:
   the gyro's is the closure, the forward gyro attitude at the rest after
   against that rest's inclination (the larger of it and the backward
   pass's at the rest before: the whole drift of one pass alone, a bound for
   the fused one; it holds the gyro's drift and the accelerometer bias turned
   with the sensor, as the accelerations see them); VQF's is
   the RMS over the motion of the tilt the linear acceleration (a_e with the
   gyro attitude, less gravity) pulls the fused passes to: |w_f LP_f + (1 -
   w_f) LP_b| / |g|, LP the first-order low-pass with tau_acc forward and
   backward in time. The gyro must also leave the smaller zero-velocity
   closure: |v| at the rest after, integrated as steps 2 and 3 do before
   their correction (``velocity_closure``; the true velocity is 0 at both
   rests, so this is the acceleration error of the whole chain, attitude and
   accelerometer bias, over the motion). Else the VQF passes keep the motion.
   No other constant enters.
2. **Gravity and accelerometer offset at the rests.** a_e = R(q) a, with q
   the smoothed attitude. At each rest the mean of a_e is gravity [0, 0, |g|]
   plus the earth-frame accelerometer offset, learned together (as the core's
   earth frame does, imud/core/integration.py). In a motion each pass carries
   the value of the rest it came from, so the reference is the same blend,
   g(t) = w_f g_before + (1 - w_f) g_after, and a = a_e - g(t).
3. **Velocity and position per motion.** v integrates a from v = 0 at the
   last rest sample before the motion to the first rest sample after it
   (semi-implicit, as the core sums, sec. 3.4.6). The velocity error of a
   bounded acceleration error (tilt, offsets) grows as a random walk, so the
   smoothed velocity is the RTS smoother's (H. E. Rauch, F. Tung, C. T.
   Striebel, AIAA J. 3(8), 1965) for a velocity random walk with the
   zero-velocity measurements of the two rests: the Brownian bridge,
   v_s(t) = v(t) - v_end (t - t0) / T, exactly 0 at both rests (the closed
   form; no Kalman recursion is needed for it). Position p_i = p_i-1 + v_s,i dt_i,
   held at rest. A motion the recording ends in has no end measurement: its
   velocity is the plain integral, with g_before. A motion the recording
   starts in is taken from rest (as the core takes it).

Samples the core skipped (``FLAG_BAD_VALUE``, ``FLAG_BAD_DT``) are not used;
their rows repeat the previous row (NaN before the first good one).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from imud.core.jit import NJ
from imud.core.vqf import vqf_heading, vqf_state, vqf_update
from imud.rotation.arrays import (nlerp, quat_conj, quat_mul, quat_normalize, quat_rotate,
                                  shortest_arc)
from imud.rotation.scalar import quat_integrate_gyr
from imud.schema import FLAG_BAD_DT, FLAG_BAD_VALUE, IN_ACC, IN_GYR, IN_MAG, IN_T, OUT, SMOOTH_COLS

P_FLOOR = 1e-6   # relative variance of a pass at rest: only keeps the weights defined (0 / 0)


@njit(**NJ)
def _vqf_pass(p, c, s, gyr, acc, mag, use_mag, dt, q):
    """One VQF pass over the rows as given (forward, or reversed with the gyro negated), row i
    after the time step dt[i]; writes q (N, 4). (vqf_run steps by the nominal period.)"""
    for i in range(gyr.shape[0]):
        mx, my, mz = (mag[i, 0], mag[i, 1], mag[i, 2]) if use_mag else (0.0, 0.0, 0.0)
        w, x, y, z = vqf_update(p, c, s, gyr[i, 0], gyr[i, 1], gyr[i, 2], acc[i, 0], acc[i, 1], acc[i, 2],
                                mx, my, mz, use_mag, dt[i], False)
        if use_mag:
            w, x, y, z = vqf_heading(s, w, x, y, z)
        q[i, 0], q[i, 1], q[i, 2], q[i, 3] = w, x, y, z


def backwards(gyr: np.ndarray) -> np.ndarray:
    """The rates in reversed order, each moved to the other end of its step: a rate is the mean
    over the step before its sample, so reversed row j (row n - 1 - j) steps to it from row
    n - j with that row's rate (row 0: the last rate)."""
    return np.concatenate([gyr[-1:], gyr[:0:-1]])


def attitude_passes(t, acc, gyr, mag, vqf_params, vqf_coeffs) -> tuple[np.ndarray, np.ndarray]:
    """(q_f, q_b): VQF forward and over the time-reversed samples, both (N, 4) sensor -> earth
    at each sample (9D when ``mag`` is given, else 6D)."""
    n = len(t)
    ts = float(vqf_coeffs[0]["gyr_ts"])
    step = np.diff(t)
    step = np.where(step > 0.0, step, ts)      # the core skipped any other: the good rows only
    dt_f = np.concatenate([[ts], step])
    dt_b = np.concatenate([[ts], step[::-1]])  # reversed row j follows original row n - j
    use_mag = mag is not None
    mag = np.zeros((0, 3)) if mag is None else mag
    out = []
    for sign, order, dt, rates in ((1.0, slice(None), dt_f, gyr), (-1.0, slice(None, None, -1), dt_b, backwards(gyr))):
        q = np.empty((n, 4))
        s = vqf_state(vqf_params, vqf_coeffs)
        _vqf_pass(vqf_params[0], vqf_coeffs[0], s[0], np.ascontiguousarray(sign * rates),
                  np.ascontiguousarray(acc[order]), np.ascontiguousarray(mag[order]), use_mag, dt, q)
        out.append(q[order])
    return out[0], out[1]


def time_since_rest(t: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """Seconds since the last rest sample at or before each sample (since the first sample
    before any rest)."""
    idx = np.where(rest, np.arange(len(t)), 0)
    return t - t[np.maximum.accumulate(idx)]


def pass_weights(t: np.ndarray, rest: np.ndarray, tau_acc: float) -> np.ndarray:
    """w_f: the forward pass's weight at each sample, P_b / (P_f + P_b) (module doc, 1)."""
    p_f = -np.expm1(-time_since_rest(t, rest) / tau_acc) + P_FLOOR
    p_b = -np.expm1(-time_since_rest(-t[::-1], rest[::-1])[::-1] / tau_acc) + P_FLOOR
    return p_b / (p_f + p_b)


@njit(**NJ)
def _gyro_run(q0, gyr, dt, sign, q):
    """The gyro alone from q0 (row 0) over rows 1.. (row i after dt[i]; sign -1: rows in reversed
    time with the rate negated); writes q (N, 4)."""
    w, x, y, z = q0[0], q0[1], q0[2], q0[3]
    q[0, 0], q[0, 1], q[0, 2], q[0, 3] = w, x, y, z
    for i in range(1, gyr.shape[0]):
        w, x, y, z = quat_integrate_gyr((w, x, y, z), (sign * gyr[i, 0], sign * gyr[i, 1], sign * gyr[i, 2]),
                                        dt[i])
        q[i, 0], q[i, 1], q[i, 2], q[i, 3] = w, x, y, z


def tilt_error(q_est: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """Inclination angle (rad) of the earth-frame rotation q_ref (x) q_est^-1: its tilt about a
    horizontal axis (small angles; the heading part is left out)."""
    d = quat_mul(q_ref, quat_conj(q_est))
    d = np.where(d[..., :1] < 0.0, -d, d)
    return 2.0 * np.hypot(d[..., 1], d[..., 2])


def lowpass(x: np.ndarray, dt: np.ndarray, tau: float) -> np.ndarray:
    """First-order low-pass with time constant tau from 0 (rest: no linear acceleration)."""
    y = np.empty_like(x)
    acc = np.zeros(x.shape[1])
    for i in range(len(x)):
        acc = acc + min(1.0, dt[i] / tau) * (x[i] - acc)
        y[i] = acc
    return y


def rest_attitude(q: np.ndarray, acc: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """q with the inclination of each rest's mean specific force at its samples (heading kept)."""
    qa = q.copy()
    for r0, r1 in true_runs(rest):
        f = acc[r0:r1].mean(axis=0)
        up = quat_rotate(q[r0:r1], np.tile(f / np.linalg.norm(f), (r1 - r0, 1)))
        qa[r0:r1] = quat_normalize(quat_mul(shortest_arc(up, np.tile([0.0, 0.0, 1.0], (r1 - r0, 1))), q[r0:r1]))
    return qa


def gyro_motion(t, acc, gyr, qa, w_f, a, e, bias_a, bias_e, tau):
    """Rows a (the rest sample before) .. e (the first after) of one motion: (q, w, e_gyro,
    e_vqf): the fused gyro passes and their weights, the two expected errors (module doc, 1)."""
    b = e + 1
    dt = np.concatenate([[0.0], np.diff(t[a:b])])
    gf, gb = np.empty((b - a, 4)), np.empty((b - a, 4))
    _gyro_run(qa[a], gyr[a:b] - bias_a, dt, 1.0, gf)
    rdt = np.concatenate([[0.0], dt[1:][::-1]])
    _gyro_run(qa[e], backwards(gyr[a:b]) - bias_e, rdt, -1.0, gb)
    gb = gb[::-1]
    tt = t[a:b] - t[a]
    T = tt[-1]
    w = (T - tt) ** 2 / ((T - tt) ** 2 + tt ** 2)
    qg = nlerp(gf, gb, 1.0 - w)
    e_gyro = float(max(tilt_error(gf[-1], qa[e]), tilt_error(gb[0], qa[a])))   # either direction of time
    a_e = quat_rotate(qg, acc[a:b])
    lin = (a_e - (w[:, None] * a_e[0] + (1.0 - w[:, None]) * a_e[-1]))[:, :2]
    lp_f = lowpass(lin, dt, tau)
    lp_b = lowpass(lin[::-1], rdt, tau)[::-1]
    wv = w_f[a:b, None]
    tilt = np.linalg.norm(wv * lp_f + (1.0 - wv) * lp_b, axis=1) / np.linalg.norm(a_e[0])
    return qg, w, e_gyro, float(np.sqrt(np.mean(tilt ** 2)))


def velocity_closure(dt, acc, q, w, g_before, g_after) -> float:
    """|v| at the first rest sample after a motion (rows: its samples and that one, each after
    its dt), integrated with attitude q and reference weights w as steps 2 and 3 do before the
    zero-velocity correction: the velocity error the attitude's and the offsets' acceleration
    errors built up over the motion (the true velocity is 0 at both rests)."""
    lin = quat_rotate(q, acc) - (w[:, None] * g_before + (1.0 - w[:, None]) * g_after)
    return float(np.linalg.norm((lin * dt[:, None]).sum(axis=0)))


def gyro_motions(t, acc, gyr, rest, q, w_f, tau) -> tuple[np.ndarray, np.ndarray]:
    """(q, w_f): the fused VQF attitude and weights with the motions the gyro witnesses
    better replaced (and their rests' attitude by the rest's inclination) (module doc, 1)."""
    q_vqf, w_vqf = q, w_f
    q, w_f = q.copy(), w_f.copy()
    n = len(t)
    qa = rest_attitude(q, acc, rest)
    rests = true_runs(rest)
    which = np.full(n, -1)
    for k, (r0, r1) in enumerate(rests):
        which[r0:r1] = k
    taken = set()
    for s, e in true_runs(~np.asarray(rest, bool)):
        if s == 0 or e >= n:
            continue                         # no rest on one side: nothing to start or close from
        a = s - 1
        ra, re = rests[which[a]], rests[which[e]]
        qg, w, e_gyro, e_vqf = gyro_motion(t, acc, gyr, qa, w_f, a, e, gyr[ra[0]:ra[1]].mean(axis=0),
                                           gyr[re[0]:re[1]].mean(axis=0), tau)
        if e_gyro >= e_vqf:
            continue
        m, dt = slice(a + 1, e + 1), np.diff(t[a:e + 1])
        g_vqf = [quat_rotate(q_vqf[r0:r1], acc[r0:r1]).mean(axis=0) for r0, r1 in (ra, re)]
        g_gyro = [quat_rotate(qa[r0:r1], acc[r0:r1]).mean(axis=0) for r0, r1 in (ra, re)]
        if (velocity_closure(dt, acc[m], qg[1:], w[1:], *g_gyro)
                < velocity_closure(dt, acc[m], q_vqf[m], w_vqf[m], *g_vqf)):
            q[a:e + 1], w_f[a:e + 1] = qg, w
            taken.update((which[a], which[e]))
    for k in taken:
        r0, r1 = rests[k]
        q[r0:r1] = qa[r0:r1]
    return q, w_f


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, end-exclusive) index of each run of True in ``mask`` (a motion: of not rest)."""
    m = np.asarray(mask, bool).astype(np.int8)
    edges = np.diff(np.concatenate([[0], m, [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def smooth_track(t, a_e, w_f, rest) -> tuple[np.ndarray, np.ndarray]:
    """(velocity, position) (N, 3), earth frame, from a_e = R(q) a (module doc, 2 and 3)."""
    n = len(t)
    vel, pos = np.zeros((n, 3)), np.zeros((n, 3))
    segs = true_runs(~np.asarray(rest, bool))
    base = np.zeros(3)
    prev_end = 0
    for k, (s, e) in enumerate(segs):
        pos[prev_end:s] = base
        nxt = segs[k + 1][0] if k + 1 < len(segs) else n
        g_before = a_e[prev_end:s].mean(axis=0) if s > prev_end else None
        g_after = a_e[e:nxt].mean(axis=0) if nxt > e else None
        g_before = g_after if g_before is None else g_before
        g_after = g_before if g_after is None else g_after
        a = max(s - 1, 0)                  # v = 0 here (rest, or the recording's first sample)
        b = e + 1 if e < n else n          # the first rest sample after: v = 0 there too
        w = w_f[a + 1:b, None]
        acc = a_e[a + 1:b] - (w * g_before + (1.0 - w) * g_after)
        dt = np.diff(t[a:b])[:, None]
        v = np.cumsum(acc * dt, axis=0)
        if e < n:
            tau = t[a + 1:b] - t[a]
            v -= np.outer(tau / tau[-1], v[-1])
            v[-1] = 0.0                    # exactly, not to rounding
        vel[a + 1:b] = v
        pos[a + 1:b] = base + np.cumsum(v * dt, axis=0)
        base = pos[b - 1].copy()
        prev_end = e
    pos[prev_end:] = base
    return vel, pos


def smooth(data: np.ndarray, out: np.ndarray, vqf_params: np.ndarray, vqf_coeffs: np.ndarray,
           use_mag: bool) -> np.ndarray:
    """The smoothed columns (N, len(SMOOTH_COLS)) of a whole run.

    ``data``: the calibrated input the core ran on (schema.IN_COLS), ``out`` its output
    (schema.OUT_COLS: state and flags are read), ``vqf_params``/``vqf_coeffs`` the core's
    VQF records (imud.core.pipeline.Core.arrays), ``use_mag``: 9D (the core's filter uses
    the magnetometer) or 6D.
    """
    n = len(data)
    res = np.full((n, len(SMOOTH_COLS)), np.nan)
    flags = np.nan_to_num(out[:, OUT["flags"]]).astype(np.int64)
    good = np.flatnonzero((flags & (FLAG_BAD_VALUE | FLAG_BAD_DT)) == 0)
    if len(good) == 0:
        return res
    d = data[good]
    t, acc, gyr = d[:, IN_T], d[:, IN_ACC], d[:, IN_GYR]
    mag = np.where(np.isfinite(d[:, IN_MAG]), d[:, IN_MAG], 0.0) if use_mag else None  # 0: no reading (VQF)
    rest = out[good, OUT["state"]] < 0.5
    q_f, q_b = attitude_passes(t, acc, gyr, mag, vqf_params, vqf_coeffs)
    tau = float(vqf_params[0]["tau_acc"])
    w_f = pass_weights(t, rest, tau)
    q, w_f = gyro_motions(t, acc, gyr, rest, nlerp(q_f, q_b, 1.0 - w_f), w_f, tau)
    vel, pos = smooth_track(t, quat_rotate(q, acc), w_f, rest)
    rows = np.hstack([q, vel, pos])
    # each row: the last good row at or before it (the core's held rows of skipped samples)
    held = np.searchsorted(good, np.arange(n), side="right") - 1
    ok = held >= 0
    res[ok] = rows[held[ok]]
    return res
