"""``imud evaluate``: score the core against BROAD's optical ground truth.

INPUT is a BROAD HDF5 trial or a ROS bag with a reference pose topic
(``/truth/pose``, docs/ros.md). For each mode (a core preset, or the
configuration given with -c) every INPUT trial is run through the core and
scored: orientation RMSE (BROAD metric) of the pipeline's and of the
running filter's quaternion, and
dead-reckoning errors 1, 2, 5 and 10 s after each start from rest, plus the
drift at the end of each motion phase (imud/evaluation/deadreckoning.py
says how the estimate's heading is aligned). Prints a table per trial and a
summary per BROAD group (mean of per-trial RMSE; medians and means of the
dead-reckoning errors over the group's starts), the whole-phase drift of the
mode's offline smoother (``imud replay --smooth``, docs/smoothing.md), then
imud beside the anchors (imud/evaluation/anchors.py: VQF-9D/6D when ``vqf`` is installed,
imud's Madgwick filter, the thesis preset, VQF attitude + earth-frame dead
reckoning), computed once per trial. ``--json OUT.json`` also writes every
result per trial and named estimator (the anchors too), with the
orientation error over time (imud/evaluation/report.py), for
``imud plot evaluation``.
"""

from __future__ import annotations

import sys
import time

from imud.cli import add_progress_option, add_topic_option, with_warnings
from imud.cli.progress import Progress, progress_wanted
from imud.config import load_config
from imud.errors import InputError
from imud.evaluation.broad_eval import (
    core_positions_line,
    evaluate_trial,
    group_summaries,
    group_table,
    load_trials,
    offsets_line,
    trial_table,
)
from imud.evaluation.anchors import (VQF_MISSING, anchor_estimators, comparison, dead_reckoning_table, load_vqf,
                                     notes, orientation_tables, six_d_estimator, trial_anchors)
from imud.evaluation.report import Report, imud_estimators
from imud.io.readers import read_samples
from imud.replay import replay
from imud.schema import IN_T


def add_parser(sub, help: str) -> None:
    p = sub.add_parser("evaluate", help=help,
                       description="Score the core against BROAD's optical ground truth: orientation RMSE and dead-reckoning errors per trial and per BROAD group, beside the anchors: VQF-9D/6D, Madgwick, the thesis preset, VQF attitude + earth-frame dead reckoning (method: docs/replay-output.md).")
    p.add_argument("inputs", metavar="INPUT", nargs="+",
                   help="BROAD trial files (.hdf5), or ROS bags with a reference pose topic (docs/ros.md)")
    p.add_argument("-c", "--config", metavar="CONFIG",
                   help="YAML configuration; its core section applies on top of each mode's preset")
    p.add_argument("--mode", choices=("thesis", "default", "both", "config"),
                   help="core preset(s) to evaluate: thesis, default (the best mode), both; "
                        "config = the configuration file as it is (default: both, or config with -c)")
    add_topic_option(p)
    add_progress_option(p)
    p.add_argument("--json", metavar="OUT.json",
                   help="also write all results per trial and estimator, with error series, for `imud plot evaluation`")
    p.set_defaults(func=run)


def modes(args) -> list[tuple[str, dict | None]]:
    """(label, overrides for load_config) per mode to run."""
    mode = args.mode or ("config" if args.config else "both")
    if mode == "config":
        return [("config", None)]
    names = ["thesis", "default"] if mode == "both" else [mode]
    return [(n, {"preset": n}) for n in names]


def describe(core_cfg) -> str:
    keys = ("filter", "beta", "propagation", "frame", "zero_velocity", "gyro_bias_rest", "offset_mode",
            "tilt_from_rest", "rest_signal", "thresholds", "epsilon1", "epsilon2", "n", "rest_velocity")
    return ", ".join(f"{k}={getattr(core_cfg, k)}" for k in keys)


def run(args) -> int:
    t0 = time.perf_counter()
    plan = [(label, load_config(args.config, overrides)) for label, overrides in modes(args)]
    trials = load_trials()
    data = []
    for path in args.inputs:
        s = with_warnings("evaluate", read_samples, path, None, args.topic)
        if s.truth is None:
            raise InputError(f"{path}: has no ground truth (evaluate needs BROAD HDF5 trials, or ROS bags "
                             f"with a reference pose topic, default /truth/pose)")
        data.append(s)
    show = progress_wanted(args.progress)
    vqf = load_vqf()
    if vqf is None:
        print(f"imud evaluate: {VQF_MISSING}", file=sys.stderr)
    thesis = load_config(None, {"preset": "thesis"}).core
    reuse = any(cfg.core == thesis for _, cfg in plan)   # a mode runs the anchors' thesis parameters
    anchors = [None] * len(data)

    def anchors_of(i: int):
        """The anchors of trial i, computed at the first mode that needs them."""
        if anchors[i] is None:
            s = data[i]
            meter = Progress(show, f"imud evaluate anchors [{i + 1}/{len(data)}] {s.name}", len(s))
            anchors[i] = trial_anchors(s, thesis, trials, vqf, meter, smooth=reuse)
            meter.done()
        return anchors[i]
    n_samples = n_starts = 0
    report = Report()
    for label, cfg in plan:
        core_cfg = cfg.core
        report.modes.append({"mode": label, "config": describe(core_cfg)})
        sensor = core_cfg.frame == "sensor"
        results, comps = [], []
        for i, s in enumerate(data, 1):
            ta = anchors_of(i - 1)
            if core_cfg == thesis and ta.thesis_run is not None:
                # the anchors ran these parameters on this trial already; handed over, not kept
                run_, ta.thesis_run = ta.thesis_run, None
            else:
                meter = Progress(show, f"imud evaluate {label} [{i}/{len(data)}] {s.name}", len(s))
                run_ = replay(s, core_cfg, meter, smooth=True)
                meter.done()
            r = evaluate_trial(s.name, run_.out, len(run_.segs), run_.bad_samples, s.truth, s.rate_hz, sensor,
                               trials, smooth=run_.smooth)
            results.append(r)
            comps.append(comparison(s, core_cfg, run_.out, r, ta))
            n_samples += len(s)
            if args.json:
                entry = report.trial(s.name, r.trial, r.groups, s.rate_hz, s.truth, s.data[:, IN_T])
                for est in imud_estimators(label, core_cfg, run_.out, r, s.truth, entry["step"], run_.smooth):
                    report.add(s.name, est)
                report.add(s.name, six_d_estimator(label, comps[-1], s.truth, entry["step"]))
        n_starts += sum(len({x.t_start for x in r.dr.starts}) for r in results)
        print(f"== mode {label}: {describe(core_cfg)}")
        if sensor:
            print("   frame=sensor: positions integrate in the sensor frame and are rotated to the earth "
                  "frame by the orientation at each motion start (the thesis's constant-orientation assumption)")
        print()
        print("per trial (RMSE deg over movement samples; dead reckoning: median relative error of |d| and of "
              "the 3D vector over the trial's starts; drift: median |d_est - d_opt| at phase ends, causal and "
              "of the offline smoother)")
        print("   heading alignment: the estimate's displacement is rotated about up by the heading of "
              "q_opt * q_est^-1 averaged over the 1 s of rest before each start, never over the scored interval")
        print(trial_table(results))
        print()
        print("per group (RMSE: mean of per-trial RMSE, deg; dead reckoning pooled over the group's starts)")
        print(group_table(group_summaries(results, trials)))
        print()
        print(offsets_line(results))
        extra = core_positions_line(results)
        if extra:
            print(extra)
        print()
        print(f"== mode {label} beside the anchors")
        print(notes(thesis, vqf))
        print()
        print(orientation_tables(comps, trials))
        print()
        print("dead reckoning per group: median 3D relative error over the group's starts (n: imud's), "
              "median whole-phase drift |d_est - d_opt| (m)")
        print(dead_reckoning_table(comps, trials))
        print()
        sys.stdout.flush()
    if args.json:
        for s, ta in zip(data, anchors):
            step = report.trials[s.name]["step"]
            for est in anchor_estimators(ta, s.truth, step):
                report.add(s.name, est)
        print(f"imud evaluate: wrote {report.write(args.json, trials)}", file=sys.stderr)
    dt = time.perf_counter() - t0
    print(f"imud evaluate: {len(data)} trial(s) x {len(plan)} mode(s) + anchors, {n_samples} samples, "
          f"{n_starts} starts scored, {dt:.1f} s", file=sys.stderr)
    return 0
