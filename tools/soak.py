#!/usr/bin/env python3
"""The rest/motion soak: every fake trajectory over simulated hours, the table of checks.

    .venv/bin/python tools/soak.py [--minutes 30] [--seeds 0 1] [--rates 250 100] [--preset default]
                                   [--only NAME ...] [--offsets] [--set KEY=VALUE ...]

Per trajectory, rate and seed (imud.evaluation.soak, the checks of docs/soak.md):
true rests checked and those detected late, detected motions and those too
long, peak |v| against the true peak, and the earth-frame position error at
the true rests (median and max over the run, m). Exit 1 if any check fails.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from imud.config import assignments, load_config  # noqa: E402
from imud.devices.trajectories import TRAJECTORY_NAMES  # noqa: E402
from imud.evaluation.soak import SPEED_FACTOR, soak  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--rates", type=float, nargs="+", default=[250.0, 100.0])
    ap.add_argument("--preset", default="default")
    ap.add_argument("--only", nargs="+", default=list(TRAJECTORY_NAMES))
    ap.add_argument("--offsets", action="store_true", help="with the thesis's orientation-dependent offsets too")
    ap.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE", help="core settings on top of the preset")
    args = ap.parse_args()
    core = assignments(args.set, "--set")
    params = load_config(None, {"preset": args.preset, "core": core}).core
    head = (f"{'trajectory':<24} {'Hz':>4} {'seed':>4} {'off':>3} | {'rests':>5} {'late':>4} | {'motions':>7} "
            f"{'long':>4} | {'|v| max':>7} {'true':>5} | {'pos err m: med':>14} {'max':>7} | ok")
    print(f"soak: preset {args.preset}, {args.minutes:g} simulated minutes per run "
          f"(checks: rest >= 2 s detected within 0.5 s, motion <= true + 1 s, |v| <= {SPEED_FACTOR} x true peak)")
    print(head)
    print("-" * len(head))
    bad = 0
    t0 = time.perf_counter()
    for name in args.only:
        for rate in args.rates:
            for seed in args.seeds:
                for offsets in ([False, True] if args.offsets else [False]):
                    r = soak(name, rate, seed, params, 60.0 * args.minutes, offsets)
                    err = np.array(r.rest_errors) if r.rest_errors else np.array([np.nan])
                    bad += not r.ok
                    print(f"{name:<24} {rate:>4.0f} {seed:>4} {'yes' if offsets else 'no':>3} | {r.rests:>5} "
                          f"{len(r.late_rests):>4} | {r.motions:>7} {len(r.long_motions):>4} | "
                          f"{r.peak_speed:>7.2f} {r.true_peak:>5.2f} | {np.median(err):>14.3f} "
                          f"{np.max(err):>7.3f} | {'ok' if r.ok else 'FAIL'}")
                    for t, d in r.late_rests[:3]:
                        print(f"    rest at {t:.1f} s detected after {d:.2f} s")
                    for t, dd, tl in r.long_motions[:3]:
                        print(f"    motion at {t:.1f} s lasted {dd:.2f} s, true {tl:.2f} s")
                    sys.stdout.flush()
    print(f"{bad} run(s) failing, {time.perf_counter() - t0:.0f} s")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
