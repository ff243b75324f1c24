"""Anchors: reference estimators scored beside imud by ``imud evaluate`` (issues 11 and 12).

Every anchor is scored with imud's own metrics: orientation by
orientation.py's ``orientation_rmse`` over the movement samples (a group's
value is the mean of its trials' RMSEs), dead reckoning by deadreckoning.py's
``score_dead_reckoning`` (per start at the horizons, and the whole-phase
drift). The anchors are computed once per trial, whatever modes are run.

Orientation:

- **VQF-9D, VQF-6D online**: the ``vqf`` package (D. Laidig, T. Seel,
  Information Fusion 91, 2023), ``VQF(1/rate)`` with its default parameters,
  ``updateBatch(gyr rad/s, acc m/s², mag µT)``; ``quat9D``/``quat6D`` are
  sensor -> earth [w, x, y, z]. Its 9D earth frame is ENU (z up, y along the
  horizontal magnetic field), BROAD's ``opt_quat`` frame: pinned in
  tests/evaluation/test_anchors.py. A non-finite reading is given to VQF as a
  zero vector, which it skips (acc, mag) or takes as no rotation (gyr). Only
  when ``vqf`` is installed (dev and eval extras).
- **Madgwick 9D**: imud's own running filter, ``fqw..fqz`` of a run of the
  thesis preset (Madgwick, beta 0.1, 9D whenever a sample has a magnetometer
  reading; sec. 2.3); the same run is the thesis dead-reckoning anchor.
- **6D**: without a magnetometer the heading is arbitrary, so 6D estimates
  are compared by BROAD's inclination error, 2·acos sqrt(e_w² + e_z²) of the
  earth-frame error e = q_est ⊗ q_true⁻¹ (Laidig et al., Data 6(7) 2021,
  sec. 4): a turn of the estimate's earth frame about the vertical changes
  e_w and e_z but not e_w² + e_z², so it is heading-free (pinned in the tests).

Dead reckoning:

- **thesis preset**: its pipeline as ``evaluate_trial`` scores it (sec. 3.4;
  sensor-frame displacement rotated by the orientation at each motion start).
- **VQF attitude + earth frame** (:func:`earth_frame_track`): with q the
  VQF-9D quaternion, a_e = R(q) a − m, where m, the mean of R(q) a over the
  whole rest before the start, is gravity [0, 0, |g|] plus the earth-frame
  accelerometer offset (|g| and offset learned together). From zero velocity
  at each rest -> motion start of BROAD's ``movement`` mask, semi-implicit
  Euler as the core sums (sec. 3.4.6): v_i = v_i-1 + a_e,i dt_i,
  p_i = p_i-1 + v_i dt_i, dt_i = t_i − t_i-1; at rest v = 0 and p is held.
  Causal, except that the segmentation is BROAD's (true) one. A phase without
  rest before it (the trial starts moving) is not integrated (NaN).
- **VQF attitude + end-of-motion zero-velocity correction** (whole phases
  only): the same, with the velocity drift removed linearly over each phase
  as imud's zero-velocity correction does (imud/core/integration.py):
  v_zv(t) = v(t) − v_end (t − t0)/T, t0 the sample before the start, T to the
  last motion sample. It needs the phase's end, so only its whole-phase drift
  is scored, not the starts.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from importlib import metadata

import numpy as np

from imud.core.params import CoreParams
from imud.evaluation.broad_eval import FQ_COLS, Q_COLS, _f, _pct, evaluate_trial, group_summaries
from imud.evaluation.deadreckoning import (HORIZONS_S, DeadReckoningResult, movement_phases, phases_only,
                                           score_dead_reckoning, summarise_drift, summarise_starts)
from imud.evaluation.orientation import orientation_rmse
from imud.evaluation.report import estimator
from imud.io.samples import Samples
from imud.replay import CoreRun, replay
from imud.rotation.arrays import quat_rotate
from imud.schema import IN_ACC, IN_GYR, IN_MAG, IN_T, OUT

VQF_MISSING = "vqf not installed: no VQF anchors"
VQF9, VQF6, MADGWICK, THESIS, VQF_ZV = "vqf9d", "vqf6d", "madgwick", "thesis", "vqf_zv"


def load_vqf():
    """The ``vqf`` module, or None when it is not installed."""
    try:
        import vqf  # optional (dev and eval extras): only the VQF anchors need it
    except ImportError:
        return None
    return vqf


def vqf_version() -> str:
    return metadata.version("vqf")


def run_vqf(vqf, samples: Samples) -> dict:
    """VQF online over the samples: ``{"quat9D": (N, 4), "quat6D": (N, 4)}``, sensor -> earth ENU.

    ``quat9D`` only when some sample has a magnetometer reading. Non-finite
    readings go in as zero vectors (see the module docstring).
    """
    def clean(cols):
        x = np.array(samples.data[:, cols], np.float64, order="C")
        x[~np.isfinite(x).all(axis=1)] = 0.0
        return x

    out = vqf.VQF(1.0 / samples.rate_hz).updateBatch(clean(IN_GYR), clean(IN_ACC),
                                                     clean(IN_MAG) if samples.has_mag else None)
    return {k: out[k] for k in ("quat9D", "quat6D") if k in out}


def earth_frame_track(t: np.ndarray, acc: np.ndarray, q: np.ndarray, movement: np.ndarray,
                      zero_velocity: bool = False) -> np.ndarray:
    """Earth-frame positions (N, 3) m from the attitude ``q`` and BROAD's segmentation (module docstring)."""
    a_e = quat_rotate(np.asarray(q, np.float64), np.asarray(acc, np.float64))
    pos = np.full((len(t), 3), np.nan)
    base, prev_end = np.zeros(3), 0
    for s, e in movement_phases(movement):
        pos[prev_end:s] = base
        gravity = a_e[prev_end:s].mean(axis=0) if s > prev_end else np.full(3, np.nan)
        prev_end = e
        if not np.isfinite(gravity).all():
            continue
        dt = np.diff(t[s - 1:e])[:, None]
        v = np.cumsum((a_e[s:e] - gravity) * dt, axis=0)
        if zero_velocity:
            tau = t[s:e] - t[s - 1]
            v -= np.outer(tau / tau[-1], v[-1])
        pos[s:e] = base + np.cumsum(v * dt, axis=0)
        if np.isfinite(pos[e - 1]).all():
            base = pos[e - 1]
    pos[prev_end:] = base
    return pos


@dataclass
class Anchor:
    name: str                          # as in the JSON and the notes
    q: np.ndarray | None               # (N, 4) its attitude, sensor -> earth (None: another anchor's)
    orientation: dict                  # orientation_rmse of q ({} without one)
    dr: DeadReckoningResult | None = None
    heading_free: bool = False         # 6D: compare the inclination only


@dataclass
class TrialAnchors:
    name: str
    anchors: dict = field(default_factory=dict)   # key (VQF9, ...) -> Anchor
    thesis_run: CoreRun | None = None             # the thesis preset's replay, for a thesis mode to reuse


def madgwick_name(params: CoreParams) -> str:
    return f"Madgwick gain {params.beta:g}, filter {params.filter} (imud's fq of a thesis preset run)"


def trial_anchors(samples: Samples, thesis: CoreParams, trials: dict, vqf=None, progress=None,
                  smooth: bool = False) -> TrialAnchors:
    """Every anchor of one BROAD trial; ``thesis``: the thesis preset's core parameters;
    ``smooth``: the thesis run with the smoother's columns too, kept as ``thesis_run`` for a
    mode with the same parameters to take instead of replaying the trial again."""
    truth = samples.truth
    opt_q, opt_p, movement = truth["opt_quat"], truth["opt_pos"], truth["movement"]
    rate, t, acc = samples.rate_hz, samples.data[:, IN_T], samples.data[:, IN_ACC]
    run_ = replay(samples, thesis, progress, smooth=smooth)
    res = TrialAnchors(samples.name, thesis_run=run_ if smooth else None)
    th = evaluate_trial(samples.name, run_.out, len(run_.segs), run_.bad_samples, truth, rate,
                        thesis.frame == "sensor", trials)
    res.anchors[THESIS] = Anchor("thesis preset", run_.out[:, [OUT[c] for c in Q_COLS]], th.quat, th.dr)
    if th.filt:
        res.anchors[MADGWICK] = Anchor(madgwick_name(thesis), run_.out[:, [OUT[c] for c in FQ_COLS]], th.filt)
    if vqf is None:
        return res
    qs = run_vqf(vqf, samples)
    q6 = qs["quat6D"]
    res.anchors[VQF6] = Anchor("VQF-6D online (vqf)", q6, orientation_rmse(q6, opt_q, movement), heading_free=True)
    if "quat9D" in qs:
        q9 = qs["quat9D"]
        ori = orientation_rmse(q9, opt_q, movement)
        dr = score_dead_reckoning(earth_frame_track(t, acc, q9, movement), q9, opt_p, opt_q, movement, rate)
        res.anchors[VQF9] = Anchor("VQF-9D online (vqf), earth-frame dead reckoning", q9, ori, dr)
        dr_zv = score_dead_reckoning(earth_frame_track(t, acc, q9, movement, zero_velocity=True), q9, opt_p,
                                     opt_q, movement, rate)
        res.anchors[VQF_ZV] = Anchor("VQF-9D + zero-velocity correction (whole phases, non-causal)", None, {},
                                     phases_only(dr_zv))
    return res


def anchor_estimators(ta: TrialAnchors, truth: dict, step: int) -> list[dict]:
    """The anchors as named estimators of ``imud evaluate --json`` (report.py)."""
    return [estimator(a.name, a.q, truth, step, None, a.dr, anchor=True,
                      **({"heading_free": True} if a.heading_free else {})) for a in ta.anchors.values()]


# --------------------------------------------------------------------------
# tables


@dataclass
class Comparison:
    """One trial of one mode: imud beside the anchors."""

    name: str
    groups: list
    imud: dict                         # orientation_rmse of the mode's q
    imud_6d: dict                      # the same mode with filter 6d
    dr: DeadReckoningResult            # the mode's dead reckoning
    anchors: TrialAnchors
    q_6d: np.ndarray                   # (N, 4) the 6D mode's q
    dr_smooth: DeadReckoningResult | None = None   # the mode's offline smoother (whole phases)


def comparison(samples: Samples, params: CoreParams, out: np.ndarray, result, ta: TrialAnchors) -> Comparison:
    """A mode's output ``out`` and its ``evaluate_trial`` result beside the trial's anchors; the mode's
    6D counterpart (the same parameters with filter 6d) is run here."""
    six = out if params.filter == "6d" else replay(samples, dataclasses.replace(params, filter="6d")).out
    q_6d = six[:, [OUT[c] for c in Q_COLS]]
    rmse_6d = orientation_rmse(q_6d, samples.truth["opt_quat"], samples.truth["movement"])
    return Comparison(samples.name, result.groups, result.quat, rmse_6d, result.dr, ta, q_6d, result.dr_smooth)


def six_d_estimator(label: str, comp: Comparison, truth: dict, step: int) -> dict:
    """The mode's 6D counterpart as a named estimator of the JSON (orientation only)."""
    return estimator(f"imud {label}, filter 6d", comp.q_6d, truth, step, label, heading_free=True)


def _ori(c: Comparison, key: str) -> dict:
    if key == "imud":
        return c.imud
    if key == "imud_6d":
        return c.imud_6d
    a = c.anchors.anchors.get(key)
    return a.orientation if a else {}


def _mean(comps: list[Comparison], key: str, metric: str) -> float:
    vals = [_ori(c, key).get(metric, np.nan) for c in comps]
    vals = [v for v in vals if np.isfinite(v)]
    return float(np.mean(vals)) if vals else np.nan


def _ratio(a: float, b: float) -> float:
    return a / b if np.isfinite(a) and np.isfinite(b) and b > 0 else np.nan


ORI_BLOCKS = (("imud", "imud"), ("VQF-9D", VQF9), ("VQF-6D", VQF6), ("Madgwick 9D", MADGWICK))
METRICS = ("total", "heading", "inclination")


def _ori_row(label: str, value) -> str:
    """``value(key, metric)``: the RMSE (deg) to print."""
    cells = " | ".join(" ".join(_f(value(k, m)) for m in METRICS) for _, k in ORI_BLOCKS)
    ratios = " ".join(_f(_ratio(value("imud", m), value(VQF9, m))) for m in ("total", "inclination"))
    i6, v6 = value("imud_6d", "inclination"), value(VQF6, "inclination")
    return f"{label[:44]:<44} | {cells} | {ratios} | {_f(i6)} {_f(v6)} {_f(_ratio(i6, v6))}"


def _ori_head() -> list[str]:
    top = " | ".join(f"{n:^20}" for n, _ in ORI_BLOCKS)
    sub = " | ".join(" ".join(f"{m[:4] if m != 'total' else 'tot':>6}" for m in METRICS) for _ in ORI_BLOCKS)
    top = f"{'':<44} | {top} | {'imud / VQF-9D':^13} | {'6D inclination':^20}"
    sub = f"{'':<44} | {sub} | {'tot':>6} {'incl':>6} | {'imud':>6} {'VQF':>6} {'ratio':>6}"
    return [top, sub, "-" * len(sub)]


def orientation_tables(comps: list[Comparison], trials: dict) -> str:
    """Per trial and per group: imud and the orientation anchors (tot/head/incl), and imud / VQF."""
    lines = ["per trial (RMSE deg over movement samples)", *_ori_head()]
    for c in comps:
        lines.append(_ori_row(c.name, lambda k, m, c=c: _ori(c, k).get(m, np.nan)))
    lines += ["", "per group, trials in brackets (mean of per-trial RMSE, deg; ratios of the group means)",
              *_ori_head()]
    for g in group_summaries(comps, trials):
        lines.append(_ori_row(f"{g.name} ({len(g.trials)})", lambda k, m, g=g: _mean(g.trials, k, m)))
    return "\n".join(lines)


DR_BLOCKS = (("imud", "imud"), ("thes", THESIS), ("VQF", VQF9))
SMOOTHED = "smoothed"
DRIFT_BLOCKS = (("imud", "imud"), ("smoothed", SMOOTHED), ("thesis", THESIS), ("VQF", VQF9), ("VQF+ZV", VQF_ZV))


def _dr(comps: list[Comparison], key: str) -> list[DeadReckoningResult]:
    if key == "imud":
        return [c.dr for c in comps]
    if key == SMOOTHED:
        return [c.dr_smooth for c in comps if c.dr_smooth is not None]
    return [c.anchors.anchors[key].dr for c in comps if key in c.anchors.anchors]


def dead_reckoning_table(comps: list[Comparison], trials: dict, horizons=HORIZONS_S) -> str:
    """Per group: median 3D relative error per horizon and median whole-phase drift, imud vs the anchors."""
    hs = "".join(f" | {f'{h:g}s n':>5} " + " ".join(f"{n:>6}" for n, _ in DR_BLOCKS) for h in horizons)
    head = f"{'group (trials)':<24}{hs} | drift m " + " ".join(f"{n:>8}" for n, _ in DRIFT_BLOCKS)
    lines = [head, "-" * len(head)]
    for g in group_summaries(comps, trials):
        summ = {k: summarise_starts([s for d in _dr(g.trials, k) for s in d.starts], horizons) for _, k in DR_BLOCKS}
        cells = "".join(f" | {summ['imud'][float(h)]['n']:>5} "
                        + " ".join(_pct(summ[k][float(h)]["3d_median"], 5) for _, k in DR_BLOCKS)
                        for h in horizons)
        drift = [summarise_drift([p for d in _dr(g.trials, k) for p in d.phases])["median"] for _, k in DRIFT_BLOCKS]
        lines.append(f"{g.name + f' ({len(g.trials)})':<24}{cells} | {'':7} "
                     + " ".join(_f(v, "{:8.2f}", 8) for v in drift))
    return "\n".join(lines)


def notes(thesis: CoreParams, vqf) -> str:
    """What the anchors are, printed above their tables."""
    v = f"vqf {vqf_version()}, VQF(1/rate) with its defaults, online updateBatch" if vqf else VQF_MISSING
    return "\n".join([
        f"anchors, scored as imud is: VQF-9D/6D ({v}); Madgwick 9D: fqw..fqz (imud's running Madgwick filter, "
        f"gain {thesis.beta:g}, filter {thesis.filter}: 9D with a magnetometer) of a dedicated run of the thesis "
        "preset, the same run as the thesis dead-reckoning anchor",
        "   6D: the heading is arbitrary without a magnetometer, so imud 6D (this mode with filter 6d) and VQF-6D "
        "are compared by the inclination error (BROAD's heading-free part of the error)",
        "   dead reckoning: thesis = the thesis preset's pipeline; VQF = a_e = R(q_VQF9D) a - mean of R(q) a over "
        "the rest before each start (|g| + earth-frame offset), integrated from v = 0 at each start of BROAD's "
        "movement mask; VQF+ZV = the same with the velocity drift removed linearly over each phase "
        "(non-causal: whole-phase drift only); smoothed = this mode's offline smoother (imud replay --smooth, "
        "docs/smoothing.md: VQF forward and backward or, per motion, the gyro alone where its closures are "
        "smaller; zero velocity at both ends of each of the mode's motions; "
        "non-causal: whole-phase drift only)",
    ])
