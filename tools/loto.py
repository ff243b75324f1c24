#!/usr/bin/env python3
"""Leave-one-trial-out check of a core change on the BROAD trials.

    .venv/bin/python tools/loto.py CHANGE [CHANGE ...] [--trials DIR] [--base PRESET]

CHANGE is ``name=key:value,key:value`` (core settings on top of ``--base``,
YAML values), e.g. ``nohold=vqf_motion_hold:0``. Every variant and the base
run over every trial once; then for each trial left out, the score of the
other trials (the metric ``imud evaluate`` prints: mean of per-trial
orientation RMSE, median 3D dead-reckoning error at 1/2/5 s over their
starts) and the left-out trial's own score, base and variant side by side.
A change that only helps because of one trial shows here: its gain vanishes
when that trial is left out. No constant is fitted by this tool; a change
chosen from a physical argument is kept if it holds in most folds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from imud.config import assignments, load_config  # noqa: E402
from imud.evaluation.broad_eval import evaluate_trial, load_trials  # noqa: E402
from imud.evaluation.deadreckoning import summarise_starts  # noqa: E402
from imud.io.readers import read_samples  # noqa: E402
from imud.replay import replay  # noqa: E402

HORIZONS = (1.0, 2.0, 5.0)


def parse_change(text: str) -> tuple[str, dict]:
    name, _, body = text.partition("=")
    return name, assignments(filter(None, body.split(",")), f"change {name}", sep=":")


def score(results) -> dict:
    """Mean per-trial orientation RMSE and pooled median 3D dead-reckoning error."""
    out = {k: float(np.mean([r.quat[k] for r in results])) for k in ("total", "inclination")}
    summ = summarise_starts([s for r in results for s in r.dr.starts], HORIZONS)
    for h in HORIZONS:
        out[f"dr{h:g}"] = summ[h]["3d_median"]
    return out


def fmt(d: dict) -> str:
    return (f"{d['total']:5.2f} {d['inclination']:5.2f} | "
            + " ".join(f"{100 * d[f'dr{h:g}']:4.0f}%" for h in HORIZONS))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("changes", nargs="+", metavar="CHANGE")
    ap.add_argument("--trials", default=str(REPO.parent / "shared" / "data" / "broad"))
    ap.add_argument("--base", default="default")
    args = ap.parse_args()
    files = sorted(Path(args.trials).glob("*.hdf5"))
    trials = load_trials()
    samples = [read_samples(f) for f in files]
    variants = [("base", {})] + [parse_change(c) for c in args.changes]
    results = {}
    for name, core in variants:
        params = load_config(None, {"preset": args.base, "core": core}).core
        results[name] = []
        for s in samples:
            run = replay(s, params)
            results[name].append(evaluate_trial(s.name, run.out, len(run.segs), run.bad_samples, s.truth,
                                                s.rate_hz, params.frame == "sensor", trials))
    head = "total  incl |  1 s   2 s   5 s"
    for name, _ in variants[1:]:
        print(f"== {name} vs base ({args.base}); columns: {head}")
        print(f"{'left out':<46} {'others, base':<32} {'others, ' + name:<32} {'trial, base':<32} trial, {name}")
        wins = 0
        for i, s in enumerate(samples):
            rest = [j for j in range(len(samples)) if j != i]
            ob = score([results["base"][j] for j in rest])
            ov = score([results[name][j] for j in rest])
            tb, tv = score([results["base"][i]]), score([results[name][i]])
            wins += ov["total"] <= ob["total"]
            print(f"{s.name[:46]:<46} {fmt(ob):<32} {fmt(ov):<32} {fmt(tb):<32} {fmt(tv)}")
        print(f"all: base {fmt(score(results['base']))}, {name} {fmt(score(results[name]))}; "
              f"orientation no worse on the others in {wins} of {len(samples)} folds\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
