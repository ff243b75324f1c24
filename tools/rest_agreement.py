#!/usr/bin/env python3
"""Per-sample agreement of the core's rest/motion labels with BROAD's ``movement`` mask.

Usage: tools/rest_agreement.py [-c CONFIG] [--set key=value ...] [TRIAL.hdf5 ...]
(default: every trial in ../shared/data/broad). Prints one line per trial:
agreement, and the fractions of movement samples labelled motion (recall) and
of rest samples labelled rest.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from imud.config import assignments, load_config  # noqa: E402
from imud.settings import replace_validated  # noqa: E402
from imud import schema as L  # noqa: E402
from imud.core.pipeline import Core  # noqa: E402
from imud.io.broad import read_broad  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trials", nargs="*", type=Path)
    ap.add_argument("-c", "--config", default=None)
    ap.add_argument("--preset", default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="core setting override, YAML value (e.g. rest_gyr=0.3)")
    args = ap.parse_args(argv)
    overrides = {"preset": args.preset} if args.preset else None
    core_cfg = load_config(args.config, overrides).core
    core_cfg = replace_validated(core_cfg, assignments(args.set, "--set"), "core", "--set")
    trials = args.trials or sorted((REPO.parent / "shared" / "data" / "broad").glob("*.hdf5"))
    total_agree = total_n = 0
    print(f"{'trial':48s} {'agree':>6s} {'motion|mov':>10s} {'rest|rest':>9s} {'segments':>8s}")
    for path in trials:
        s = read_broad(path)
        b, rate, movement = s.data, s.rate_hz, s.truth["movement"]
        core = Core(core_cfg, rate)
        out, segs = core.process(b)
        motion = out[:, L.OUT["state"]] == 1
        agree = np.mean(motion == movement)
        recall = np.mean(motion[movement]) if movement.any() else float("nan")
        rest_ok = np.mean(~motion[~movement]) if (~movement).any() else float("nan")
        total_agree += int(np.sum(motion == movement))
        total_n += len(b)
        print(f"{path.stem:48s} {agree:6.3f} {recall:10.3f} {rest_ok:9.3f} {len(segs):8d}")
    print(f"{'all samples':48s} {total_agree / total_n:6.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
