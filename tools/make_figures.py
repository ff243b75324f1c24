"""Make the figures under docs/img/ with imud's own commands, from BROAD and the fake device.

- BROAD (../shared/data/broad, real IMU with optical truth): ``imud evaluate
  --json`` over the trials, then ``imud plot evaluation`` (error over time of
  one trial, RMSE per trial and group, dead reckoning against horizon);
  ``imud plot replay`` of one trial (orientation); ``imud calibrate mag`` and
  ``gyro-bias --plot`` on trials (their rotations and rests; BROAD's
  magnetometer comes calibrated, so its fit moves little).
- The fake device's sensor model (imud.devices.sensor_model, the samples
  the daemon's fake device plays): the ``demo`` trajectory through
  ``imud plot replay`` (every figure), the six-orientation test, a rotation
  sequence with hard and soft iron and the offset poses of
  tests/calibration/synth.py through ``imud calibrate gravity|mag|offsets --plot``.
- The thesis's experiments (``imud experiments --figures``): Figs. 4.3/4.4,
  4.14-4.16 and the Volksbot paths of the 1044_0 (docs/experiments.md).
- The live page: the daemon on two fake devices, ``imud web``, a headless
  Chromium screenshot (skipped without Chromium).

PNGs are reduced to an adaptive palette (Pillow, which matplotlib brings)
so that the committed files stay small.

    python tools/make_figures.py                  # all, into docs/img
    python tools/make_figures.py --only web
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
BROAD = Path("..", "shared", "data", "broad")    # relative to the repository: titles show it so
IMG = REPO / "docs" / "img"
TRIAL = "15_undisturbed_fast_translation_A"      # the trial the repository ships a copy of
MAG_TRIAL = "07_undisturbed_fast_rotation_B"      # rotations through many directions
REST_TRIAL = "05_undisturbed_slow_rotation_with_breaks_B"   # rests between the rotations


def imud(*args, cwd=REPO) -> None:
    """One imud command; inputs are named relative to ``cwd``, as the figure titles show them."""
    cmd = [sys.executable, "-m", "imud", *map(str, args)]
    print("+ imud " + " ".join(map(str, args)), flush=True)
    subprocess.run(cmd, check=True, cwd=cwd, stdout=subprocess.DEVNULL)


def shrink(path: Path, colours: int = 160) -> None:
    from PIL import Image

    with Image.open(path) as im:
        im = im.convert("RGB").quantize(colours, method=Image.Quantize.MEDIANCUT)
    im.save(path, optimize=True)


def broad(tmp: Path) -> None:
    trials = sorted((REPO / BROAD).glob("*.hdf5"))
    ev = tmp / "broad_evaluation.json"
    # the README's table: the thesis preset with the BROAD IMU's own thresholds (its noise is
    # 25 x the 1044_0's, docs/experiments.md); the default preset is the same with or without
    imud("evaluate", *trials, "-c", REPO / "config" / "broad-imu.yaml", "--mode", "both", "--json", ev)
    for fig, name in (("error-15", "eval-error-15.png"), ("trials", "eval-trials.png"),
                      ("groups", "eval-groups.png"), ("dead-reckoning", "eval-dead-reckoning.png")):
        imud("plot", "evaluation", ev.name, "--figure", fig, "-o", IMG / name, cwd=tmp)
    imud("plot", "replay", BROAD / f"{TRIAL}.hdf5", "--figure", "orientation", "-o", IMG / "broad15-orientation.png")
    imud("calibrate", "mag", BROAD / f"{MAG_TRIAL}.hdf5", "-o", tmp / "cal.yaml", "--plot",
         IMG / "cal-mag-broad07.png")
    imud("calibrate", "gyro-bias", BROAD / f"{REST_TRIAL}.hdf5", "-o", tmp / "cal.yaml", "--plot",
         IMG / "cal-gyro-bias.png")


def fake(tmp: Path) -> None:
    import numpy as np

    sys.path.insert(0, str(REPO / "tests" / "calibration"))
    from synth import quadrant_attitudes, quiet_errors, recording, six_orientations, write_csv

    from imud.calibration.files import load_calibration
    from imud.devices.sensor_model import SensorErrors, sensor_samples
    from imud.devices.trajectories import make_trajectory
    from imud.schema import IN_MAG

    demo = tmp / "fake_demo.csv"
    write_csv(demo, sensor_samples(make_trajectory("demo", 250.0), SensorErrors(), seed=0), 250.0)
    imud("plot", "replay", demo.name, "-o", IMG / "fake-demo.png", cwd=tmp)
    # a rotation sequence through many attitudes, its magnetometer with hard and soft iron
    rot = tmp / "fake_mag_rotations.csv"
    data = recording(quadrant_attitudes(8, seed=5), quiet_errors(), seed=5, hold_s=0.3, move_s=0.4)[1]
    soft = np.array([[1.08, 0.03, 0.0], [0.03, 0.94, 0.02], [0.0, 0.02, 1.0]])
    data[:, IN_MAG] = data[:, IN_MAG] @ soft.T + [15.0, -8.0, 30.0]
    write_csv(rot, data, 250.0)
    imud("calibrate", "mag", rot.name, "-o", "cal.yaml", "--plot", IMG / "cal-mag.png", cwd=tmp)
    six = tmp / "fake_six_orientations.csv"
    errors = quiet_errors(acc_scale=np.array([0.01, -0.006, 0.004]), acc_bias=np.array([0.05, -0.03, 0.08]))
    write_csv(six, recording(six_orientations(), errors, seed=1)[1], 250.0)
    imud("calibrate", "gravity", six.name, "-o", "cal.yaml", "--plot", IMG / "cal-gravity.png", cwd=tmp)
    e = SensorErrors.ideal(9.81)
    e.acc_noise, e.gyr_noise = 280e-6 * 9.80665, 0.095 * np.pi / 180
    e.offset_params = load_calibration(REPO / "config" / "calibration" / "thesis-phidgets-imu1-kuka.yaml").offset_model
    quad = tmp / "fake_offset_poses.csv"
    write_csv(quad, recording(quadrant_attitudes(6, seed=3), e, seed=3, hold_s=3.0)[1], 250.0)
    imud("calibrate", "offsets", quad.name, "-o", "cal.yaml", "--gravity", "9.81", "--plot",
         IMG / "cal-offsets.png", cwd=tmp)


THESIS_FIGURES = ("fig4_3_1044_0_kuka", "fig4_4_1044_0_kuka", "fig4_14", "fig4_15", "fig4_16",
                  "volksbot_straight_slow_1044_0_kuka", "volksbot_straight_fast_1044_0_kuka",
                  "volksbot_curve_1044_0_kuka", "volksbot_circle_1044_0_kuka")


def thesis(tmp: Path) -> None:
    imud("experiments", "--figures", tmp)
    for name in THESIS_FIGURES:
        (tmp / f"thesis-{name}.png").replace(IMG / f"thesis-{name}.png")


def web(tmp: Path) -> None:
    sys.path.insert(0, str(REPO / "tests" / "web"))   # the browser the browser test drives
    from chromium import Chromium, find_chromium

    from imud.harness import DaemonProc, start_web, stop_process

    if find_chromium() is None:
        print("no chromium: web screenshot skipped", file=sys.stderr)
        return
    devices = [{"name": "imu0", "kind": "fake", "rate_hz": 250.0, "trajectory": "demo", "realtime": True,
                "loop": True, "seed": 0},
               {"name": "imu1", "kind": "fake", "rate_hz": 100.0, "trajectory": "volksbot_curve",
                "realtime": True, "loop": True, "seed": 1}]
    with DaemonProc.running(tmp, devices) as d:
        proc, url = start_web(d.pub, tmp / "web.stderr")
        try:
            with Chromium(1500, 1250) as c:
                c.goto(url)
                c.wait_for("document.querySelectorAll('section.device[data-seq]').length == 2", 60)
                c.evaluate("(() => { const s = document.querySelector('#window'); s.value = '30'; "
                           "s.dispatchEvent(new Event('change')); return 1; })()")
                time.sleep(28)
                c.screenshot(IMG / "web.png")
        finally:
            stop_process(proc)
    print(f"wrote {IMG / 'web.png'}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", choices=("broad", "fake", "thesis", "web"), action="append")
    args = ap.parse_args()
    IMG.mkdir(parents=True, exist_ok=True)
    start = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        for name, make in (("broad", broad), ("fake", fake), ("thesis", thesis), ("web", web)):
            if not args.only or name in args.only:
                make(Path(tmp))
    for p in sorted(IMG.glob("*.png")):
        if p.stat().st_mtime >= start - 1:      # written now
            shrink(p)
        print(f"{p.relative_to(REPO)}: {p.stat().st_size // 1024} KiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
