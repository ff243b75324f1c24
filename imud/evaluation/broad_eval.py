"""Evaluate the core on BROAD trials: per-trial results and per-group summaries.

Groups come from ``broad_trials.json`` beside this file (a copy of BROAD's
trials.json, CC BY 4.0, so that ``imud evaluate`` works without the data
folder). Orientation: the BROAD metric (orientation.py) for the pipeline's
quaternion (qw..qz: the default preset's VQF at all times; the thesis
preset's Madgwick at rest, gyro propagation during motion) and for the
continuously running estimator (fqw..fqz); a group's value is
the mean of its trials' RMSEs, as BROAD defines it. Dead reckoning
(deadreckoning.py): relative errors pooled over all starts of a group's
trials (median and mean), and the drift at the end of each motion phase.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imud.schema import FLAG_MOTION_START, OUT, SMOOTH
from imud.evaluation.deadreckoning import (HORIZONS_S, DeadReckoningParams, DeadReckoningResult, phases_only,
                                           score_dead_reckoning, summarise_drift, summarise_starts)
from imud.rotation.arrays import quat_rotate
from imud.evaluation.orientation import orientation_rmse

TRIALS_JSON = Path(__file__).with_name("broad_trials.json")

Q_COLS = ["qw", "qx", "qy", "qz"]
FQ_COLS = ["fqw", "fqx", "fqy", "fqz"]
POS_COLS = ["pos_e", "pos_n", "pos_u"]
SQ_COLS = ["sqw", "sqx", "sqy", "sqz"]          # the offline smoother's (schema.SMOOTH_COLS)
SPOS_COLS = ["spos_e", "spos_n", "spos_u"]
ROTATION_SPLIT_DEG = 30.0   # deg, diagnostic split of the starts by how much the sensor turned


def load_trials() -> dict:
    with open(TRIALS_JSON, encoding="utf-8") as f:
        return json.load(f)


def trial_key(stem: str, trials: dict) -> str | None:
    """The BROAD trial name a file stem refers to ("broad_15_undisturbed..." -> "15_undisturbed...")."""
    if stem in trials:
        return stem
    for name in trials:
        if stem.endswith(name):
            return name
    m = re.match(r"(?:broad_)?(\d\d)_", stem)
    if m:
        hits = [n for n in trials if n.startswith(m.group(1) + "_")]
        if len(hits) == 1:
            return hits[0]
    return None


@dataclass
class TrialResult:
    name: str                 # file stem
    trial: str | None         # BROAD trial name (None: not in trials.json)
    groups: list
    samples: int
    rest_agreement: float     # fraction of samples whose state (1 motion) equals BROAD's movement
    quat: dict                # orientation_rmse of qw..qz
    filt: dict                # orientation_rmse of fqw..fqz (empty if the core has no fq columns)
    dr: DeadReckoningResult
    segments: int
    bad_samples: int
    sensor_frame: bool
    dr_core: DeadReckoningResult | None = None   # sensor frame: scored on the core's own pos_* too
    dr_smooth: DeadReckoningResult | None = None  # the offline smoother's track: whole phases only


def estimate_positions(out: np.ndarray, sensor_frame: bool) -> np.ndarray:
    """The estimate's causal position track in its earth frame (ENU), (N, 3) m.

    Earth (and planar) frame: the core's ``pos_e, pos_n, pos_u``.

    Sensor frame (the thesis, sec. 3.4.6): the displacement of a motion is
    integrated per sensor axis (``dist_x..z``), which is only meaningful
    for a constant orientation (the thesis's KUKA moves). To compare it in
    the earth frame it is rotated by the orientation at its motion start,
    q0 (the filter's, sec. 3.4.3): p(i) = p(start-1) + R(q0) dist(i),
    held at rest. This uses only values known at sample i (causal). (The
    core's own pos_* in sensor mode rotates each velocity increment by the
    current orientation instead; ``sensor_positions="core"`` selects that.)
    """
    if not sensor_frame:
        return out[:, [OUT[c] for c in POS_COLS]]
    dist = out[:, [OUT[c] for c in ("dist_x", "dist_y", "dist_z")]]
    q = out[:, [OUT[c] for c in Q_COLS]]
    flags = np.nan_to_num(out[:, OUT["flags"]]).astype(np.int64)
    starts = np.flatnonzero(flags & FLAG_MOTION_START)
    track = np.zeros((len(out), 3))
    base = np.zeros(3)
    bounds = list(starts) + [len(out)]
    for k, s in enumerate(starts):
        e = bounds[k + 1]
        if s > 0:
            base = track[s - 1].copy()
        q0 = np.tile(q[s], (e - s, 1))
        track[s:e] = base + quat_rotate(q0, dist[s:e])
    return track


def evaluate_trial(name: str, out: np.ndarray, segments: int, bad_samples: int, truth: dict,
                   rate_hz: float, sensor_frame: bool, trials: dict,
                   params: DeadReckoningParams | None = None, sensor_positions: str = "q0",
                   smooth: np.ndarray | None = None) -> TrialResult:
    """Score one trial's core output against its BROAD truth; ``smooth``: the offline smoother's
    columns of the same run (schema.SMOOTH_COLS), scored by their whole-phase drift (non-causal:
    a track that knows where each motion ends says nothing from a start)."""
    movement = truth["movement"]
    q = out[:, [OUT[c] for c in Q_COLS]]
    quat = orientation_rmse(q, truth["opt_quat"], movement)
    filt = {}
    if all(c in OUT for c in FQ_COLS):
        filt = orientation_rmse(out[:, [OUT[c] for c in FQ_COLS]], truth["opt_quat"], movement)
    pos = estimate_positions(out, sensor_frame and sensor_positions == "q0")
    dr = score_dead_reckoning(pos, q, truth["opt_pos"], truth["opt_quat"], movement, rate_hz, params)
    state = out[:, OUT["state"]]
    agree = float(np.mean((state > 0.5) == movement)) if len(state) else float("nan")
    key = trial_key(name, trials["trials"])
    groups = list(trials["trials"][key]["groups"]) if key else ["all_trials"]
    dr_core = None
    if sensor_frame and sensor_positions == "q0":
        dr_core = score_dead_reckoning(estimate_positions(out, False), q, truth["opt_pos"], truth["opt_quat"],
                                       movement, rate_hz, params)
    dr_smooth = None
    if smooth is not None:
        dr_smooth = phases_only(score_dead_reckoning(
            smooth[:, [SMOOTH[c] for c in SPOS_COLS]], smooth[:, [SMOOTH[c] for c in SQ_COLS]], truth["opt_pos"],
            truth["opt_quat"], movement, rate_hz, params))
    return TrialResult(name, key, groups, len(out), agree, quat, filt, dr, segments, bad_samples, sensor_frame,
                       dr_core, dr_smooth)


# --------------------------------------------------------------------------
# summaries and tables


@dataclass
class GroupSummary:
    name: str
    trials: list = field(default_factory=list)


def group_summaries(results: list[TrialResult], trials: dict) -> list[GroupSummary]:
    """Groups in trials.json order that hold at least one evaluated trial."""
    out = []
    for g in trials["groups"]:
        members = [r for r in results if g["name"] in r.groups]
        if members:
            out.append(GroupSummary(g["name"], members))
    return out


def _f(x, fmt="{:6.2f}", width=6):
    if x is None or not np.isfinite(x):
        return "-".rjust(width)
    return fmt.format(x)


def _pct(x, width=6):
    """A percentage cell; always led by a space, so that cells written side by side stay apart
    (a 10 s error of the thesis preset reaches 100000 %)."""
    text = _f(100.0 * x if x is not None and np.isfinite(x) else np.nan, "{:5.0f}%", width)
    return text if text.startswith(" ") else " " + text


ORI_KEYS = ("total", "heading", "inclination")
ORI_HEAD = f"{'q tot':>6} {'head':>6} {'incl':>6} | {'fq tot':>6} {'head':>6} {'incl':>6}"


def _ori_cells(q, fq) -> str:
    """The cells under ORI_HEAD: ``q``, ``fq`` the RMSEs (ORI_KEYS) of the pipeline's and of
    the running filter's quaternion."""
    return " ".join(_f(x) for x in q) + " | " + " ".join(_f(x) for x in fq)


def trial_table(results: list[TrialResult], horizons=HORIZONS_S) -> str:
    """Per trial: rest/motion agreement, orientation RMSE (deg), dead-reckoning errors."""
    hs = "".join(f"  {h:g}s mag   3d" for h in horizons)
    head = (f"{'trial':<44} {'agree':>6} | {ORI_HEAD} | {'segs':>5} {'starts':>6}{hs} | {'drift m':>7} "
            f"{'smooth':>7}")
    lines = [head, "-" * len(head)]
    for r in results:
        summ = summarise_starts(r.dr.starts, horizons)
        cells = "".join(f"  {_pct(summ[float(h)]['mag_median'], 6)}{_pct(summ[float(h)]['3d_median'], 5)}"
                        for h in horizons)
        drift = summarise_drift(r.dr.phases)
        smooth = summarise_drift(r.dr_smooth.phases) if r.dr_smooth else {"median": np.nan}
        n_starts = len({s.t_start for s in r.dr.starts})
        fq = r.filt or {}
        lines.append(
            f"{r.name[:44]:<44} {_pct(r.rest_agreement)} | "
            f"{_ori_cells([r.quat[k] for k in ORI_KEYS], [fq.get(k) for k in ORI_KEYS])} | "
            f"{r.segments:>5} {n_starts:>6}{cells} | {_f(drift['median'], '{:7.2f}', 7)} "
            f"{_f(smooth['median'], '{:7.2f}', 7)}")
    return "\n".join(lines)


def group_table(groups: list[GroupSummary], horizons=HORIZONS_S) -> str:
    """Per group: mean of per-trial RMSE; dead-reckoning medians and means over the group's starts."""
    hs = "".join(f" | {h:g}s: n  med mag  3d  mean mag  3d" for h in horizons)
    head = f"{'group':<20} {'trials':>6} | {ORI_HEAD}{hs} | drift m: n   med  mean"
    lines = [head, "-" * len(head)]
    for g in groups:
        def mean(key, which="quat"):
            vals = [getattr(r, which).get(key, np.nan) if getattr(r, which) else np.nan for r in g.trials]
            vals = [v for v in vals if np.isfinite(v)]
            return float(np.mean(vals)) if vals else np.nan
        starts = [s for r in g.trials for s in r.dr.starts]
        summ = summarise_starts(starts, horizons)
        cells = ""
        for h in horizons:
            s = summ[float(h)]
            cells += (f" | {s['n']:>6} {_pct(s['mag_median'], 6)}{_pct(s['3d_median'], 5)} "
                      f"{_pct(s['mag_mean'], 7)}{_pct(s['3d_mean'], 5)}")
        drift = summarise_drift([p for r in g.trials for p in r.dr.phases])
        lines.append(
            f"{g.name[:20]:<20} {len(g.trials):>6} | "
            f"{_ori_cells([mean(k) for k in ORI_KEYS], [mean(k, 'filt') for k in ORI_KEYS])}{cells} | "
            f"{drift['n']:>9} {_f(drift['median'], '{:5.2f}', 5)} {_f(drift['mean'], '{:5.2f}', 5)}")
    return "\n".join(lines)


def core_positions_line(results: list[TrialResult]) -> str | None:
    """Sensor frame: the all-trials medians scored on the core's pos_* instead of R(q0) dist."""
    if not any(r.dr_core is not None for r in results):
        return None
    summ = summarise_starts([s for r in results if r.dr_core for s in r.dr_core.starts])
    cells = " / ".join(_pct(v["3d_median"], 0).strip() for v in summ.values())
    return (f"scored on the core's own pos_e/n/u instead (sensor-frame velocity increments rotated by the "
            f"current orientation): all trials median 3D error {cells} at "
            f"{' / '.join(f'{h:g}' for h in summ)} s")


def offsets_line(results: list[TrialResult]) -> str:
    """The heading offsets the alignment applied at the starts (how far the estimate's heading was off)."""
    offs = np.array(sorted({(r.name, s.t_start): abs(s.offset_deg) for r in results for s in r.dr.starts}.values()))
    skipped: dict = {}
    for r in results:
        for k, v in r.dr.skipped.items():
            skipped[k] = skipped.get(k, 0) + v
    rot = []
    for h in HORIZONS_S:
        r_h = [s.rot_deg for r in results for s in r.dr.starts if s.horizon_s == h and np.isfinite(s.rot_deg)]
        rot.append(f"{np.median(r_h):.0f}" if r_h else "-")
    text = ("optical rotation of the sensor over the scored interval (what sensor-frame integration "
            f"suffers from), median: {' / '.join(rot)} deg at {' / '.join(f'{h:g}' for h in HORIZONS_S)} s\n")
    for h in HORIZONS_S:
        sel = [x for r in results for x in r.dr.starts if x.horizon_s == h and np.isfinite(x.rot_deg)]
        lo = [x.rel_3d for x in sel if x.rot_deg < ROTATION_SPLIT_DEG]
        hi = [x.rel_3d for x in sel if x.rot_deg >= ROTATION_SPLIT_DEG]
        if lo and hi:
            text += (f"  {h:g} s: median 3D error {_pct(np.median(lo), 0).strip()} over {len(lo)} starts rotating "
                     f"< {ROTATION_SPLIT_DEG:g} deg, {_pct(np.median(hi), 0).strip()} over {len(hi)} rotating more\n")
    text += "heading offset at the starts (estimate vs optical, from the 1 s of rest before each start): "
    text += (f"median {np.median(offs):.1f} deg, max {offs.max():.1f} deg over {len(offs)} starts"
             if len(offs) else "no start scored")
    if skipped:
        text += "; not scored: " + ", ".join(f"{k} x{v}" for k, v in sorted(skipped.items()))
    return text


