"""Against the real daemon: imud record (and SIGTERM / kill -9 of the daemon while recording),
imud monitor and imud pipe."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from daemon.helpers import LAUNCH, DaemonProc, running_daemon
from imud.harness import free_port

from imud.client import Control
from imud.io.recording import TruncatedRecording, read_recording, scan

DEVICES = [{"name": "imu0", "kind": "fake", "rate_hz": 250.0},
           {"name": "imu1", "kind": "fake", "rate_hz": 100.0}]


@pytest.fixture
def daemon(tmp_path):
    with running_daemon(tmp_path, DEVICES, script={"imu0": {"speed": 1.0}, "imu1": {"speed": 1.0}}) as d:
        yield d


def contiguous(block) -> bool:
    return len(block) > 0 and np.array_equal(block.seq, block.seq[0] + np.arange(len(block)))


def test_record_command_for_a_duration(daemon, tmp_path):
    out = tmp_path / "rec" / "a.imudrec"
    out.parent.mkdir()
    r = subprocess.run([sys.executable, str(LAUNCH), "record", str(out), "--ctl", daemon.ctl,
                        "--duration", "1.5"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr + daemon.stderr()
    assert f"recording to {out}" in r.stderr
    assert "done after 1.5 s" in r.stdout
    with warnings.catch_warnings():
        warnings.simplefilter("error")      # closed cleanly: no warning
        got = read_recording(out)
    assert scan(out).complete
    for name, rate in (("imu0", 250), ("imu1", 100)):
        info, block = got[name]
        assert info["name"] == name and info["rate_hz"] == rate
        assert contiguous(block)
        assert f"  {name}: {len(block)} samples" in r.stdout
        assert 0.5 * rate <= len(block) <= 3 * rate        # ~1.5 s worth, loosely: busy machine
    # the same path again: refused, nothing overwritten
    r2 = subprocess.run([sys.executable, str(LAUNCH), "record", str(out), "--ctl", daemon.ctl,
                         "--duration", "0.2"], capture_output=True, text=True, timeout=60)
    assert r2.returncode == 2 and "exists" in r2.stderr
    assert scan(out).complete


def test_record_stopped_by_ctrl_c(daemon, tmp_path):
    out = tmp_path / "b.imudrec"
    p = subprocess.Popen([sys.executable, str(LAUNCH), "record", str(out), "--ctl", daemon.ctl],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "recording to" in p.stderr.readline()
        time.sleep(1.0)
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=30)
    finally:
        if p.poll() is None:   # failed: leave no recorder behind
            p.kill()
            p.wait()
    assert p.returncode == 0, stderr
    assert "stopped by Ctrl-C" in stdout
    assert contiguous(read_recording(out)["imu0"][1])
    assert Control(daemon.ctl).call("status")["daemon"]["recording"] is None


def test_a_call_interrupted_while_waiting_leaves_control_usable(daemon, monkeypatch):
    """Ctrl-C during a call (imud record renews its lease every second) must not leave the
    REQ socket waiting for that reply: record_stop after it would fail to send."""
    ctl = Control(daemon.ctl, timeout_ms=5000)
    real = Control._answered

    def interrupted(self, sock):
        monkeypatch.setattr(Control, "_answered", real)
        raise KeyboardInterrupt

    monkeypatch.setattr(Control, "_answered", interrupted)
    with pytest.raises(KeyboardInterrupt):
        ctl.call("ping")
    assert ctl.call("ping")["pong"] is True
    ctl.close()


def test_record_without_a_daemon_is_a_clear_error(tmp_path):
    r = subprocess.run([sys.executable, str(LAUNCH), "record", str(tmp_path / "c"), "--ctl",
                        f"tcp://127.0.0.1:{free_port()}", "--timeout", "0.3"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "no answer" in r.stderr
    assert not (tmp_path / "c").exists()


def test_sigterm_to_the_daemon_while_recording_closes_the_file(daemon, tmp_path):
    out = tmp_path / "d.imudrec"
    Control(daemon.ctl).call("record_start", path=str(out))
    time.sleep(1.5)
    daemon.stop()                              # SIGTERM
    assert daemon.proc.returncode == 0, daemon.stderr()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = read_recording(out)
    rec = scan(out)
    assert rec.complete and rec.problem is None
    for name in ("imu0", "imu1"):
        assert contiguous(got[name][1])
        assert rec.end["samples"][name] == len(got[name][1])


def test_kill_9_of_the_daemon_while_recording(daemon, tmp_path):
    out = tmp_path / "e.imudrec"
    ctl = Control(daemon.ctl)
    ctl.call("record_start", path=str(out))
    time.sleep(2.5)
    before = ctl.call("status")["devices"]["imu0"]["samples"]   # consumed >= 1 s before the kill
    time.sleep(1.1)
    daemon.proc.send_signal(signal.SIGKILL)
    daemon.proc.wait(10)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = read_recording(out)
    assert all(issubclass(w.category, TruncatedRecording) for w in caught)
    assert not scan(out).complete
    block = got["imu0"][1]
    assert contiguous(block)
    # every sample the daemon had taken from its ring more than a second before the kill is there
    # (recording started with the ring's later samples: count from the first recorded seq)
    assert block.seq[-1] + 1 >= before, (block.seq[0], block.seq[-1], before)


def test_monitor_and_pipe_against_the_real_daemon(daemon):
    r = subprocess.run([sys.executable, str(LAUNCH), "monitor", daemon.pub, "--frames", "3",
                        "--interval", "0.7"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    last = "imud monitor " + r.stdout.split("imud monitor ")[-1]
    assert "link: ok" in last, last
    for name in ("imu0", "imu1"):
        assert f"== {name}  SIMULATED  [streaming]" in last, last
    assert "roll " in last and " deg" in last and "velocity [" in last
    assert " --  --  -- " not in last.split("== imu0")[1].split("last segment")[0], last
    r = subprocess.run([sys.executable, str(LAUNCH), "pipe", daemon.pub, "-n", "30"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    import json
    kinds = {json.loads(line)["topic"] for line in r.stdout.splitlines()}
    assert {"imud/imu0/raw", "imud/imu0/orientation", "imud/imu0/motion"} <= kinds, kinds


def test_monitor_on_the_shipped_default_config(tmp_path):
    """config/imud.yaml (the real fake device), on free ports: the monitor shows live state."""
    import yaml
    cfg = yaml.safe_load((Path(__file__).resolve().parents[2] / "config" / "imud.yaml").read_text())
    d = DaemonProc(tmp_path, cfg["devices"], daemon={"log_level": "info"},
                   extra={"preset": cfg["preset"], "core": cfg["core"]})
    try:
        d.wait_ready()
        r = subprocess.run([sys.executable, str(LAUNCH), "monitor", d.pub, "--frames", "3",
                            "--interval", "0.7"], capture_output=True, text=True, timeout=60)
    finally:
        d.stop()
    assert r.returncode == 0, r.stderr
    last = "imud monitor " + r.stdout.split("imud monitor ")[-1]
    assert "link: ok" in last and "== imu0  SIMULATED  [streaming]" in last, last
    rate = float(last.split("== imu0")[1].split("rate ")[1].split(" Hz")[0])
    assert 150 < rate < 350, last          # the fake device at its nominal 250 Hz, loosely
