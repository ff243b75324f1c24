"""imud replay and imud evaluate on the BROAD trial the repository ships."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from conftest import imud
from imud.schema import OUT_COLS, SEG_COLS
from imud.io.csv import read_table

REPO = Path(__file__).resolve().parents[2]
TRIAL = REPO / "tests" / "data" / "broad_15_undisturbed_fast_translation_A.hdf5"
DOC = REPO / "docs" / "replay-output.md"




def test_replay_writes_documented_columns_with_finite_values(tmp_path):
    proc = imud("replay", TRIAL, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out_path = tmp_path / "broad_15_undisturbed_fast_translation_A.imud.csv"   # default names, in cwd
    seg_path = tmp_path / "broad_15_undisturbed_fast_translation_A.segments.csv"
    cols, out = read_table(out_path)
    assert cols == OUT_COLS
    assert out.shape == (52556, len(OUT_COLS))
    assert np.isfinite(out).all()
    q = out[:, 1:5]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-8)
    assert set(np.unique(out[:, OUT_COLS.index("state")])) <= {0.0, 1.0}
    seg_cols, segs = read_table(seg_path)
    assert seg_cols == SEG_COLS and len(segs) >= 1
    # the one summary line
    summary = proc.stderr.strip().splitlines()[-1]
    assert re.match(r"imud replay: 1 device\(s\), 52556 samples, \d+ segments, 0 bad samples, [\d.]+ s -> ", summary)
    # every column is documented with its unit
    doc = DOC.read_text()
    for c in OUT_COLS + SEG_COLS:
        assert re.search(rf"`{c}`|`{c},|, {c}[,`]", doc), f"{c} not documented in {DOC.name}"


def test_replay_to_stdout_and_thesis_config(tmp_path):
    (tmp_path / "thesis.yaml").write_text("preset: thesis\n")
    csv = tmp_path / "in.csv"
    t = np.arange(600) / 100.0
    rows = ["t,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z"]
    for i, ti in enumerate(t):
        ax = 2.0 if 300 <= i < 320 else (-2.0 if 320 <= i < 340 else 0.0)   # a push and a stop
        rows.append(f"{ti:.2f},{ax},0,9.81,0,0,0")
    csv.write_text("\n".join(rows) + "\n")
    proc = imud("replay", csv, "-c", "thesis.yaml", "-o", "-", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == ",".join(OUT_COLS) and len(lines) == 601
    assert not list(tmp_path.glob("*.segments.csv"))
    assert "600 samples" in proc.stderr


def test_evaluate_shipped_trial(tmp_path):
    proc = imud("evaluate", TRIAL, "--json", "ev.json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    assert "== mode thesis" in text and "== mode default" in text
    row = next(line for line in text.splitlines() if line.startswith("broad_15_undisturbed_fast_translation_A"))
    numbers = [float(x) for x in re.findall(r"(\d+\.\d+)", row.split("|")[2])]   # fq total, heading, inclination
    assert len(numbers) == 3 and all(0 < x < 30 for x in numbers)
    assert "translation" in text and "fast" in text          # groups from the shipped trials.json
    assert re.search(r"imud evaluate: 1 trial\(s\) x 2 mode\(s\)", proc.stderr)
    # the anchors beside each mode, the same figures as in the JSON
    default = text[text.index("== mode default beside the anchors"):]
    doc = json.loads((tmp_path / "ev.json").read_text())
    (trial,) = doc["trials"]
    est = {e["name"]: e for e in trial["estimators"]}
    vqf9 = est["VQF-9D online (vqf), earth-frame dead reckoning"]
    assert vqf9["anchor"] and {"VQF-6D online (vqf)", "thesis preset", "imud default, filter 6d"} <= set(est)
    assert est["imud default, filter 6d"]["heading_free"] and not est["imud default"].get("anchor")
    anchor_row = next(line for line in default.splitlines() if line.startswith("broad_15"))
    cells = [c.split() for c in anchor_row.split("|")]
    assert cells[1][0] == f"{est['imud default']['orientation']['total']:.2f}"
    assert cells[2] == [f"{vqf9['orientation'][k]:.2f}" for k in ("total", "heading", "inclination")]
    assert float(cells[5][0]) == pytest.approx(est["imud default"]["orientation"]["total"]
                                               / vqf9["orientation"]["total"], abs=0.006)
    dr_row = next(line for line in default.splitlines() if line.startswith("all_trials (1)") and "%" in line)
    ten_s = dr_row.split("|")[4].split()                    # 10 s: n, imud, thesis, VQF
    assert ten_s[3] == f"{100 * vqf9['dead_reckoning']['summary']['10.0']['3d_median']:.0f}%"
    zv = est["VQF-9D + zero-velocity correction (whole phases, non-causal)"]["dead_reckoning"]
    assert zv["starts"] == [] and float(dr_row.split("|")[-1].split()[-1]) == pytest.approx(zv["drift"]["median"],
                                                                                            abs=0.006)
    group = next(g for g in doc["groups"] if g["name"] == "all_trials")
    assert vqf9["name"] in [e["name"] for e in group["estimators"]]


def test_replay_recording_one_output_per_device(tmp_path):
    from imud.io.recording import RecordingWriter
    from imud.ring import Block

    path = tmp_path / "walk.imudrec"
    w = RecordingWriter(path, {"phid0": {"rate_hz": 250.0}, "xs0": {"rate_hz": 100.0}})
    for name, rate, n in (("phid0", 250.0, 500), ("xs0", 100.0, 200)):
        data = np.zeros((n, 10))
        data[:, 0] = np.arange(n) / rate
        data[:, 3] = 9.81
        data[:, 7:10] = np.nan
        w.write_block(name, Block(data, np.zeros(n, np.int64), np.arange(n, dtype=np.int64), np.empty((n, 0))))
    w.close()
    proc = imud("replay", path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for name, n in (("phid0", 500), ("xs0", 200)):
        cols, out = read_table(tmp_path / f"walk.{name}.imud.csv")
        assert cols == OUT_COLS and len(out) == n
        assert (tmp_path / f"walk.{name}.segments.csv").exists()
    assert "2 device(s), 700 samples" in proc.stderr.strip().splitlines()[-1]


def test_evaluate_replays_each_trial_once_per_set_of_parameters(monkeypatch, capsys):
    """--mode both: the thesis mode takes the anchors' run of the thesis preset, so each trial
    is replayed once with each set of parameters (each preset, and its 6D counterpart), not
    the thesis preset twice."""
    import dataclasses

    import imud.cli.evaluate as cli_evaluate
    import imud.evaluation.anchors as anchors
    from imud.cli import main
    from imud.config import load_config

    presets = {}
    for name in ("thesis", "default"):
        core = load_config(None, {"preset": name}).core
        presets[name], presets[f"{name} 6d"] = core, dataclasses.replace(core, filter="6d")
    calls = []

    def counted(real):
        def replay(samples, params, *args, **kw):
            calls.append(next(name for name, p in presets.items() if p == params))
            return real(samples, params, *args, **kw)
        return replay

    monkeypatch.setattr(anchors, "replay", counted(anchors.replay))
    monkeypatch.setattr(cli_evaluate, "replay", counted(cli_evaluate.replay))
    assert main(["evaluate", str(TRIAL), "--mode", "both"]) == 0
    out = capsys.readouterr().out
    assert sorted(calls) == ["default", "default 6d", "thesis", "thesis 6d"]
    assert "== mode thesis" in out and "== mode default" in out
