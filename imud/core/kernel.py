"""The jitted per-sample pipeline (thesis sec. 2.3, 3.4, 4.1.2, 4.2.2): ``core_step`` over a block.

Per sample, in order, each a named step of its own module:

 1. check the sample and its time step (imud.core.sample);
 2. filter step: the continuously running filter, VQF or Madgwick (imud.core.filter);
 3. REST: rest step with the filter's orientation, and at a switch the motion
    start (imud.core.rest, imud.core.motion); MOTION: motion step (the
    filter's or the gyro's orientation, the quiet window), the velocity
    guard, and at a switch the end of the segment (imud.core.motion,
    imud.core.integration);
 4. integrate in the chosen frame (imud.core.integration);
 5. emit the output row (schema.OUT_COLS).

The records (imud.core.records) carry everything between calls, so
processing a recording in one call or in blocks of any size gives
bit-identical output.

The steps run for every sample are compiled into the loop (numba's
``inline="always"``, imud.core.jit.INLINE): as real calls each passes its
records and tuples through memory and LLVM cannot keep a value in a
register across them, which cost 9 % of the default preset's time and 9-18 %
of the thesis preset's (tools/bench_core.py's trial, min of 30). Steps that
run once per motion stay real calls: inlining them only adds compile time.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from imud import schema as L
from imud.core.filter import filter_start, filter_step, motion_attitude, uses_mag
from imud.core.integration import integrate, integration_acc
from imud.core.motion import (filter_in_motion, motion_end, motion_start, motion_step,
                              velocity_guard)
from imud.core.rest import rest_step
from imud.core.sample import check_sample, emit_held, read_sample, time_step
from imud.rotation.scalar import euler_from_quat
from imud.core.jit import INLINE, NJ

_O = L.OUT
O_T, O_Q, O_EUL, O_STATE, O_AREL = _O["t"], _O["qw"], _O["roll"], _O["state"], _O["arel_x"]
O_VEL, O_DIST, O_PATH, O_POS, O_FQ, O_FLAGS = (_O["vel_x"], _O["dist_x"], _O["path"], _O["pos_e"],
                                               _O["fqw"], _O["flags"])


# No reference counting in the loop (numba's _nrt=False): the inlined steps take the
# block's arrays as arguments, and each took and released a reference per sample, an atomic
# operation that waits for all pending stores (thesis preset -7 to -9 %, default -1 to -6 %). The loop
# allocates nothing (core_step does), so there is nothing to count: an allocation here
# fails to compile rather than leak.
@njit(_nrt=False, **NJ)
def process_block(block, out, segs, p, c, cal, s, wv, ws, zvb, vp, vc, vs):
    """Run the pipeline over ``block`` (N, N_IN); fill ``out`` (N, N_OUT) and ``segs``
    (at least N // 2 + 1 rows); returns the number of segments written."""
    n_seg = 0
    for i in range(block.shape[0]):
        t, acc, gyr, mag = read_sample(block, i)
        flags = check_sample(s, t, acc, gyr, mag)
        if flags & L.FLAG_BAD_VALUE:
            emit_held(out, i, t, flags, s)
            continue
        use_mag = uses_mag(p, mag, flags & L.FLAG_NO_MAG)
        first = s.initialized == 0
        dt = 0.0
        if first:
            start(c, s)
            fq = filter_start(p, s, vp, vc, vs, acc, gyr, mag, use_mag)
        else:
            dt = time_step(c, s, t)
            if dt < 0.0:
                emit_held(out, i, t, flags | L.FLAG_BAD_DT, s)
                continue
            fq = filter_step(p, s, vp, vc, vs, t, acc, gyr, mag, use_mag, dt)
        t_prev, s.t_ref = s.t_ref, t
        fa = motion_attitude(p, s, vs, t, dt, gyr, fq)
        gyr_norm = math.sqrt(gyr[0] * gyr[0] + gyr[1] * gyr[1] + gyr[2] * gyr[2]) if p.rest_gyr > 0.0 else 0.0
        integrating = False
        if s.moving == 0 or first:
            q = fq
            u, r, moving = rest_step(p, c, s, t, acc, gyr, gyr_norm, fq, first)
            if moving:
                q, r, flags = motion_start(p, c, cal, s, wv, ws, t, t_prev, acc, gyr_norm, q, u, flags)
                integrating = True
        else:
            q, r, still = motion_step(p, c, s, wv, ws, dt, acc, gyr, gyr_norm, fa)
            if velocity_guard(p, c, s, t, still):
                q, r = motion_end(p, s, segs, n_seg, zvb, t, acc, gyr, fq)
                n_seg += 1
                flags |= L.FLAG_MOTION_END
            else:
                integrating = True
        arel = integration_acc(p, cal, s, q, r, acc, integrating)
        if integrating:
            integrate(p, c, s, zvb, t, dt, q, arel)
        emit_row(out, i, t, fq if filter_in_motion(p) else q, s, arel, fq, flags)
    keep_last_row(out, s)
    return n_seg


@njit(**NJ)
def start(c, s):
    """The first good sample: the state starts (the filter from this sample, |g| as configured)."""
    s.gravity = c.gravity_start
    s.initialized = 1


@njit(**INLINE)
def emit_row(out, i, t, q, s, arel, fq, flags):
    """Output row i (schema.OUT_COLS)."""
    row = out[i]
    row[O_T] = t
    row[O_Q], row[O_Q + 1], row[O_Q + 2], row[O_Q + 3] = q
    row[O_EUL], row[O_EUL + 1], row[O_EUL + 2] = euler_from_quat(q)
    row[O_STATE] = s.moving
    row[O_AREL], row[O_AREL + 1], row[O_AREL + 2] = arel
    for k in range(3):
        row[O_VEL + k] = s.vel[k]
        row[O_DIST + k] = s.dist[k]
        row[O_POS + k] = s.pos[k]
    row[O_PATH] = s.path
    row[O_FQ], row[O_FQ + 1], row[O_FQ + 2], row[O_FQ + 3] = fq
    row[O_FLAGS] = flags


@njit(**NJ)
def keep_last_row(out, s):
    """The block's last row, repeated for skipped samples at the start of the next block."""
    n = out.shape[0]
    if n > 0:
        for k in range(L.N_OUT):
            s.last_row[k] = out[n - 1, k]
        s.last_row[O_FLAGS] = 0.0


@njit(**NJ)
def calibrate_block(block, cal):
    """gyr - runtime bias - bias, mag <- S (mag - h): a copy of ``block``, or ``block`` itself
    when nothing is on."""
    if not (cal.runtime_bias_on or cal.gyro_bias_on or cal.hard_iron_on or cal.soft_iron_on):
        return block
    g0, m0 = L.IN_GYR.start, L.IN_MAG.start
    b = block.copy()
    for i in range(b.shape[0]):
        for k in range(3):
            if cal.runtime_bias_on:
                b[i, g0 + k] -= cal.runtime_bias[k]
            if cal.gyro_bias_on:
                b[i, g0 + k] -= cal.gyro_bias[k]
            if cal.hard_iron_on:
                b[i, m0 + k] -= cal.hard_iron[k]
        if cal.soft_iron_on:
            mx, my, mz = b[i, m0], b[i, m0 + 1], b[i, m0 + 2]
            for k in range(3):
                b[i, m0 + k] = cal.soft_iron[k, 0] * mx + cal.soft_iron[k, 1] * my + cal.soft_iron[k, 2] * mz
    return b


@njit(**NJ)
def core_step(block, params, coeffs, calib, state, wv, ws, zvb, vqf_params, vqf_coeffs, vqf_state):
    """One block through calibration and :func:`process_block`: (out, segments).

    The one path of both imud.core.pipeline.Core.process and the daemon's
    jitted consumer (imud.consumer), so live and replay agree bit for bit.
    """
    cal = calib[0]
    b = calibrate_block(block, cal)
    n = b.shape[0]
    out = np.empty((n, L.N_OUT))
    segs = np.empty((n // 2 + 1, L.N_SEG))
    m = process_block(b, out, segs, params[0], coeffs[0], cal, state[0], wv, ws, zvb,
                      vqf_params[0], vqf_coeffs[0], vqf_state[0])
    return out, segs[:m].copy()
