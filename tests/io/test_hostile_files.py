"""The file failures of the issue-18 campaign: forged recording headers, repeated and
oversized chunks, CSV and HDF5 values that crashed or exhausted the reader, output paths
outside their directory, bounded memory for long inputs (tools/fuzz_recording.py and
tools/fuzz_inputs.py fuzz the same readers at large)."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest

from imud.errors import InputError
from imud.io import recording as R
from imud.io.readers import read_samples
from imud.ring import Block
from imud.schema import IN_COLS, N_IN

GOOD = {"name": "imu0", "kind": "fake", "rate_hz": 250.0, "extra_cols": []}


def block(seq0: int, n: int, k: int = 0) -> Block:
    data = np.zeros((n, N_IN))
    data[:, 0] = (seq0 + np.arange(n)) / 250.0
    data[:, 3] = 9.81
    return Block(data, np.arange(n, dtype=np.int64), seq0 + np.arange(n, dtype=np.int64),
                 np.zeros((n, k)))


def recording(path: Path, devices: list[dict], chunks: list[tuple[int, Block]], version: int = 2,
              end: bool = True) -> Path:
    """A recording written with the format's own encoder, whatever its header says."""
    header = json.dumps({"format": "imud-recording", "version": version, "in_cols": IN_COLS,
                         "devices": devices}).encode()
    head = R.encode_chunk(R.CHUNK_HEADER, R.FILE_INDEX, header)
    out = R.MAGIC + bytes([version]) + head + (head if version >= 2 else b"")
    for i, b in chunks:
        out += R.encode_chunk(R.CHUNK_DATA, i, R.encode_data(b))
    if end:
        out += R.encode_chunk(R.CHUNK_END, R.FILE_INDEX, b'{"samples": {}}')
    path.write_bytes(out)
    return path


@pytest.mark.parametrize("change, says", [
    ({"rate_hz": "abc"}, "rate_hz: expected a sample rate"),
    ({"rate_hz": 1e308}, "Hz is not a sample rate"),
    ({"rate_hz": 1e-300}, "Hz is not a sample rate"),
    ({"rate_hz": [250.0]}, "rate_hz: expected a sample rate"),
    ({"rate_hz": True}, "rate_hz: expected a sample rate"),
    ({"name": ["imu0"]}, "devices[0].name ['imu0']"),
    ({"name": "a/../../b"}, "devices[0].name 'a/../../b'"),
    ({"extra_cols": 3}, "extra_cols must be a list"),
    ({"t_clock": "utc"}, "t_clock 'utc'"),                       # issue 13's keys, checked too
    ({"core_start": [1]}, "core_start must be a saved core state"),
])
def test_forged_header_values_are_one_line_errors(tmp_path, change, says):
    path = recording(tmp_path / "h.imudrec", [{**GOOD, **change}], [(0, block(0, 5))])
    with pytest.raises(InputError, match="HEADER chunk|rate_hz") as exc:
        read_samples(path)
    assert says in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize("clock", [{"utc_offset_ns": 10 ** 30}, {"utc_offset_ns": 1.5}, "abc"])
def test_a_forged_clock_mapping_is_a_one_line_error(tmp_path, clock):
    path = recording(tmp_path / "c.imudrec", [{**GOOD, "t_clock": "host"}], [(0, block(0, 5))])
    raw = path.read_bytes()
    _, _, _, length = R._HEAD.unpack_from(raw, 8)
    header = {**json.loads(raw[20:20 + length]), "clock": clock}
    head = R.encode_chunk(R.CHUNK_HEADER, R.FILE_INDEX, json.dumps(header).encode())
    path.write_bytes(raw[:8] + head + head + raw[8 + 2 * (12 + length):])
    with pytest.raises(InputError, match="HEADER chunk: clock") as exc:
        read_samples(path)
    assert "\n" not in str(exc.value)


def test_a_forged_core_start_replays_from_a_fresh_core(tmp_path, capsys):
    """A core_start that passes the header check but not imud.io.core_state.import_core_state: imud replay
    says so in one line and replays from a fresh core (issue 13's saved state, issue 18's rule)."""
    from imud.cli import main

    forged = {"format": 1, "rate_hz": 250.0, "arrays": {"state": "nonsense"}}
    path = recording(tmp_path / "s.imudrec", [{**GOOD, "core_start": forged}],
                     [(0, block(0, 300))])
    assert main(["replay", str(path), "-o", str(tmp_path / "out.csv")]) == 0
    err = capsys.readouterr().err
    assert "core state: " in err and "replaying from a fresh core" in err
    assert (tmp_path / "out.csv").read_text().count("\n") == 301


def test_two_devices_with_one_name_are_refused(tmp_path):
    path = recording(tmp_path / "two.imudrec", [GOOD, GOOD], [(0, block(0, 5)), (1, block(0, 5))])
    with pytest.raises(InputError, match="name 'imu0' twice"):
        read_samples(path, "imu0")


def test_repeated_and_oversized_chunks_are_refused_and_reported(tmp_path):
    b1, b2 = block(0, 10), block(10, 10)
    big = block(100, R.MAX_ROWS_PER_CHUNK + 1)   # 600 000 in the campaign; the limit is 65 536
    path = recording(tmp_path / "dup.imudrec", [GOOD], [(0, b1), (0, b2), (0, b2), (0, big)])
    rec = R.scan(path)
    got = rec.devices["imu0"][1]
    assert np.array_equal(got.seq, np.arange(20))          # each sample once, in order
    reasons = [s.reason for s in rec.skips]
    assert any("repeats or reorders samples" in r for r in reasons)
    assert any("holds 65537 samples" in r for r in reasons)
    with pytest.warns(R.TruncatedRecording, match="skipped"):
        R.read_recording(path)


def test_version_1_files_are_still_read(tmp_path):
    path = recording(tmp_path / "v1.imudrec", [GOOD], [(0, block(0, 7))], version=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = read_samples(path)
    assert len(s) == 7 and s.rate_hz == 250.0


def test_resync_over_many_flips_keeps_every_sound_chunk(tmp_path):
    """One flipped bit used to drop every chunk after it (386 of 1 256 samples kept)."""
    chunks = [(0, block(10 * i, 10)) for i in range(40)]
    path = recording(tmp_path / "many.imudrec", [GOOD], chunks)
    raw = bytearray(path.read_bytes())
    rng = np.random.default_rng(18)
    bad = tmp_path / "bad.imudrec"
    kept = []
    for _ in range(200):
        flipped = bytearray(raw)
        flipped[int(rng.integers(8, len(raw)))] ^= 1 << int(rng.integers(8))
        bad.write_bytes(bytes(flipped))
        rec = R.scan(bad)
        kept.append(len(rec.devices["imu0"][1]))
    assert min(kept) >= 390          # at most one chunk of 10 of the 400 samples lost per flip


def test_replay_output_stays_in_its_directory(tmp_path):
    """A recording naming a device a/../../b would have written out.a/../../b.imud.csv."""
    path = recording(tmp_path / "esc.imudrec", [GOOD, {**GOOD, "name": "a/../../b"}],
                     [(0, block(0, 5)), (1, block(0, 5))])
    r = subprocess.run([sys.executable, "-m", "imud", "replay", str(path), "-o",
                        str(tmp_path / "out" / "x.imud.csv")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "devices[1].name 'a/../../b'" in r.stderr
    assert not list(tmp_path.parent.glob("b.*"))


@pytest.mark.parametrize("text, says", [
    ("t,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z\n0,0,0,9.8,0,0,0\n1e300,0,0,9.8,0,0,0\n", "median time step"),
    ("# rate_hz: 1e-320\nt,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z\n0,0,0,9.8,0,0,0\n1,0,0,9.8,0,0,0\n",
     "Hz is not a sample rate"),
    ("t,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z\n" + "1" * 70000 + "\n", "longer than 65536"),
])
def test_csv_values_that_crashed_are_one_line_errors(tmp_path, text, says):
    p = tmp_path / "in.csv"
    p.write_text(text)
    with pytest.raises(InputError, match=says):
        read_samples(p)


def h5(path: Path, n: int = 10, **change) -> Path:
    with h5py.File(path, "w") as f:
        for key, shape in {"imu_acc": (n, 3), "imu_gyr": (n, 3), "imu_mag": (n, 3),
                           "opt_quat": (n, 4), "opt_pos": (n, 3)}.items():
            if key not in change:
                f[key] = np.zeros(shape)
        f["movement"] = np.zeros(n, bool)
        for key, make in change.items():
            if key != "sampling_rate":
                make(f, key)
        f.attrs["sampling_rate"] = change.get("sampling_rate", 100.0)
    return path


@pytest.mark.parametrize("change, says", [
    ({"sampling_rate": 1e308}, "Hz is not a sample rate"),
    ({"sampling_rate": 1e-300}, "Hz is not a sample rate"),
    ({"imu_acc": lambda f, k: f.__setitem__(k, h5py.SoftLink("/imu_gyr"))}, "is a SoftLink"),
    ({"imu_acc": lambda f, k: f.__setitem__(k, h5py.ExternalLink("/etc/passwd", "/x"))},
     "is a ExternalLink"),
    ({"imu_acc": lambda f, k: f.create_dataset(k, (10, 3), dtype=[("a", "f8"), ("b", "i4")])},
     "expected numbers"),
    ({"imu_acc": lambda f, k: f.create_group(k)}, "not a dataset"),
])
def test_hdf5_values_that_crashed_are_one_line_errors(tmp_path, change, says):
    path = h5(tmp_path / "t.hdf5", **change)
    with pytest.raises(InputError) as exc:
        read_samples(path)
    assert says in str(exc.value) and "\n" not in str(exc.value)


def test_hdf5_declaring_a_billion_rows_is_refused_before_allocating(tmp_path):
    path = tmp_path / "huge.hdf5"
    with h5py.File(path, "w") as f:
        for key, w in {"imu_acc": 3, "imu_gyr": 3, "imu_mag": 3, "opt_quat": 4, "opt_pos": 3}.items():
            f.create_dataset(key, (10 ** 9, w), dtype="f8", chunks=(1000, w))
        f.create_dataset("movement", (10 ** 9,), dtype=bool, chunks=(1000,))
        f.attrs["sampling_rate"] = 100.0
    assert path.stat().st_size < 20_000
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.monotonic()
    with pytest.raises(InputError, match="larger than the file"):
        read_samples(path)
    assert time.monotonic() - t0 < 1.0
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 50_000   # kB


def test_a_long_csv_replays_in_bounded_memory(tmp_path):
    """imud replay streams: 10 times the rows take no more memory (a 10**6-row CSV took
    1.5 GB before, 10**7 ran out of memory; tools/bench_replay.py measures those)."""
    def make(n):
        p = tmp_path / f"n{n}.csv"
        t = np.arange(n) / 250.0
        data = np.column_stack([t, np.zeros(n), np.zeros(n), np.full(n, 9.81), np.zeros((n, 3))])
        np.savetxt(p, data, fmt="%.6g", delimiter=",", header="t,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z",
                   comments="")
        return p

    def peak_kb(p):
        # blocks of 4096 rows, so that 100 000 rows are 25 blocks and 10 000 rows 3
        code = ("import resource, sys; import imud.io.csv as c; c.BLOCK_ROWS = 4096; "
                "from imud.cli import main; rc = main(sys.argv[1:]); "
                "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); sys.exit(rc)")
        r = subprocess.run([sys.executable, "-c", code, "replay", str(p), "-o", str(p) + ".out"],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        return int(r.stdout.split()[-1])

    small, large = peak_kb(make(10_000)), peak_kb(make(100_000))
    assert large - small < 15_000, (small, large)        # kB; unstreamed: ~150 MB more
    assert sum(1 for _ in open(tmp_path / "n100000.csv.out")) == 100_001
