"""Per-sample UTC and named raw columns (issue 13), against the real daemon and sockets.

The daemon runs the real fake device in real time (its ``t`` on the host clock, as a
Phidgets or Xsens driver maps it); pipe, the client and a recording give each sample's
UTC. A device's extra raw columns reach a raw-only subscriber by their names.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
import zmq

from imud import wire
from imud.cli import main
from imud.client import Control, Subscriber
from imud.io.readers import read_samples
from imud.publisher import Publisher

from helpers import running_daemon


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    with running_daemon(tmp_path_factory.mktemp("utc"), [{"name": "imu0", "kind": "fake", "rate_hz": 250.0}]) as d:
        yield d


def test_pipe_gives_the_utc_of_every_row(daemon, capsys):
    assert main(["pipe", daemon.pub, "-n", "30", "--topic", "imud/imu0/motion"]) == 0
    now = time.time()
    lines = [json.loads(ln) for ln in capsys.readouterr().out.splitlines()]
    live = [d for d in lines if not d.get("last_value")]
    assert live
    for d in live:
        assert len(d["utc"]) == d["n_rows"] == len(d["t"])
        np.testing.assert_allclose(np.array(d["utc"]) - np.array(d["t"]), d["utc_offset_ns"] * 1e-9)
    assert abs(live[-1]["utc"][-1] - now) < 1.0        # the daemon is on this host: same clocks


def test_the_heartbeat_says_how_far_to_trust_the_utc(daemon):
    with Subscriber(daemon.pub, topics=("imud/_/heartbeat",)) as sub:
        msg = sub.recv(5000)
    clock = msg.data["clock"]
    assert abs(clock["utc_offset_ns"] - (time.time_ns() - time.monotonic_ns())) < 50e6
    assert 0 <= clock["read_uncertainty_s"] < 1e-3
    assert clock["synchronized"] in (True, False, None)
    if clock["synchronized"]:
        assert clock["uncertainty_s"] >= clock["read_uncertainty_s"]
    else:
        assert clock["uncertainty_s"] is None


def test_a_recording_gives_the_utc_of_every_sample(daemon, tmp_path):
    path = tmp_path / "r.imudrec"
    ctl = Control(daemon.ctl)
    ctl.call("record_start", path=str(path))
    time.sleep(0.6)
    ctl.call("record_stop")
    stop = time.time()
    s = read_samples(path)
    assert s.utc is not None and len(s.utc) == len(s)
    assert 0 < stop - s.utc[-1] < 1.0 and np.all(np.diff(s.utc) > 0)


def test_raw_extra_columns_have_their_names_for_a_raw_only_subscriber():
    """The Xsens's own quaternion was extra0..extra3 in pipe and Subscriber (issue 13)."""
    ctx = zmq.Context()
    try:
        pub = Publisher(ctx, "tcp://127.0.0.1:*", 1000, devices=["mti", "other"])
        names = wire.COLUMNS[wire.RAW] + ["dev_qw", "dev_qx", "dev_qy", "dev_qz"]
        pub.json("mti", wire.STATUS, {"device": "mti", "state": "streaming", "raw_columns": names})
        sub = Subscriber(pub.endpoint, topics=("imud/mti/raw",), ctx=ctx)
        rows = np.arange(2 * 15, dtype=float).reshape(2, 15)
        got, deadline = [], time.monotonic() + 5
        while len(got) < 3 and time.monotonic() < deadline:
            pub.poll_subscriptions()
            pub.rows("mti", wire.RAW, rows, 0, 1, 2)
            m = sub.recv(20)
            while m is not None:
                got.append(m)
                m = sub.recv(0)
        assert got and all(m.topic == "imud/mti/raw" for m in got)   # the status stays inside
        assert all(m.columns == names for m in got)
        assert got[0].to_dict()["dev_qw"] == [11.0, 26.0]
        sub.close()
        # without names (an older daemon) the stream is held back 1 s at most, then extraN
        sub = Subscriber(pub.endpoint, topics=("imud/other/raw",), ctx=ctx)
        t0, m = time.monotonic(), None
        while m is None and time.monotonic() - t0 < 5:
            pub.poll_subscriptions()
            pub.rows("other", wire.RAW, rows, 0, 1, 2)
            m = sub.recv(20)
        assert m.columns[-4:] == ["extra0", "extra1", "extra2", "extra3"]
        assert time.monotonic() - t0 < 2.5
        sub.close()
        pub.close()
    finally:
        ctx.destroy(0)


def test_a_recording_started_mid_session_replays_to_the_live_states(daemon, tmp_path, capsys):
    """It replayed from a fresh core: max |d vel_y| 6.5 m/s against a pipe of the same time
    (issue 13). Now it carries each core's state at its start: the replay is the live output."""
    from imud.replay import replay, start_of

    with Subscriber(daemon.pub, topics=("imud/imu0/motion", "imud/imu0/orientation")) as sub:
        while sub.recv(2000) is not None and time.monotonic() - daemon.started < 5.0:
            pass                       # the core has been running for a while (mid-session)
        path = tmp_path / "mid.imudrec"
        assert main(["ctl", daemon.ctl, "record-start", str(path)]) == 0
        live = {"motion": [], "orientation": []}
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:
            m = sub.recv(100)
            if m is not None and not m.last_value:
                live[m.kind].append(m)
        assert main(["ctl", daemon.ctl, "record-stop"]) == 0
    capsys.readouterr()
    samples = read_samples(path)
    params, start, note = start_of(samples, None)
    assert start is not None and "daemon's core state" in note
    warm, cold = replay(samples, params, start=start), replay(samples, params)
    seq = samples.seq
    from imud.schema import OUT
    for kind in ("motion", "orientation"):
        rows = np.concatenate([m.rows for m in live[kind]])
        cols = live[kind][0].columns
        rows = rows[np.isin(rows[:, 0], seq)]          # the samples both saw
        assert len(rows) > 500
        at = np.searchsorted(seq, rows[:, 0])
        for j, name in enumerate(cols[1:], start=1):
            np.testing.assert_array_equal(warm.out[at, OUT[name]], rows[:, j], err_msg=name)
    gap = max(np.nanmax(np.abs(cold.out[:, OUT[c]] - warm.out[:, OUT[c]])) for c in ("qx", "qy", "vel_x", "dist_x"))
    assert gap > 1e-6          # a fresh core is not where the daemon's was
    # imud replay does the same on the command line
    assert main(["replay", str(path), "-o", str(tmp_path / "out.csv")]) == 0
    assert "starting from the daemon's core state" in capsys.readouterr().err


def test_the_readme_s_live_example_gives_the_offline_columns(daemon):
    """Subscriber.states: the same named columns as imud.replay.process, with seq and utc."""
    import contextlib
    import io
    import re

    from imud.replay import process
    from imud.schema import OUT_COLS

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = readme.split("## Python\n", 1)[1].split("\n## ", 1)[0]
    live = re.findall(r"```python\n(.*?)```", section, re.S)[1]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(live.replace("tcp://127.0.0.1:5555", daemon.pub), {})
    utc, roll, vel = (float(v) for v in out.getvalue().split())
    assert abs(utc - time.time()) < 1.0 and abs(roll) < 3.2
    with Subscriber(daemon.pub, topics=("imud/imu0/",)) as sub:
        blocks = []
        for block in sub.states("imu0", timeout_s=5):
            blocks.append(block)
            if len(blocks) == 20:
                break
    offline = process(np.zeros((3, 3)), np.zeros((3, 3)), rate_hz=100.0)
    assert blocks[0].columns == offline.columns + ["seq", "utc"] == OUT_COLS + ["seq", "utc"]
    assert not any(np.isnan(b.data).any(axis=0)[[OUT_COLS.index(c) for c in ("qw", "vel_x", "flags")]].any()
                   for b in blocks)
    seq = np.concatenate([b["seq"] for b in blocks[1:]])       # after the last value
    assert np.all(np.diff(seq) == 1)
    with Subscriber(daemon.pub, topics=("imud/imu0/raw",)) as raw_only:
        with pytest.raises(Exception, match="subscribe to imud/imu0/"):
            next(raw_only.states("imu0"))
