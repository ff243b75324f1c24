"""``make run`` as the README has it (issue 13): the daemon's log goes to a file the
monitor shows below its view, never into it; a daemon that cannot start ends make
with its error line instead of a monitor that waits (or shows another daemon)."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time

import pytest

from conftest import REPO
from imud.harness import free_port

pytestmark = pytest.mark.skipif(not shutil.which("make") or not (REPO / ".venv/bin/imud").exists(),
                                reason="needs make and the .venv that make test builds")


def make_run(tmp_path, pub_port: int, **kw) -> subprocess.Popen:
    cfg = tmp_path / "imud.yaml"
    cfg.write_text(f"devices: [{{name: imu0, kind: fake}}]\n"
                   f"daemon: {{pub_endpoint: 'tcp://127.0.0.1:{pub_port}', "
                   f"ctl_endpoint: 'tcp://127.0.0.1:{free_port()}'}}\n")
    # -o: the installed .venv counts as up to date (no reinstall from a test)
    return subprocess.Popen(["make", "--no-print-directory", "-o", ".venv/bin/imud", "run",
                             f"CONFIG={cfg}", f"PUB=tcp://127.0.0.1:{pub_port}",
                             f"LOG={tmp_path / 'run.log'}"],
                            cwd=REPO, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, **kw)


def test_a_daemon_that_cannot_start_ends_make_run_with_its_error(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = make_run(tmp_path, port)
        try:
            out, err = proc.communicate(timeout=180)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode != 0
    assert "imud monitor: the daemon (pid" in err and "ended" in err
    assert f"daemon.pub_endpoint: cannot bind tcp://127.0.0.1:{port}" in err
    views = [f.split(f"-- {tmp_path / 'run.log'} --")[0] for f in out.split("imud monitor  ")[1:]]
    assert not any("cannot bind" in v for v in views)   # in the log below the view, never in it


def test_the_daemon_s_log_shows_below_the_view_not_in_it(tmp_path):
    proc = make_run(tmp_path, free_port())
    seen = ""
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and "ready:" not in seen:
            line = proc.stdout.readline()
            if not line:
                break
            seen += line
        os.killpg(proc.pid, signal.SIGINT)             # Ctrl-C in the terminal
        rest, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    frames = (seen + rest).split("imud monitor  ")[1:]
    assert frames, err
    last = next(f for f in reversed(frames) if "ready:" in f)
    view, log = last.split(f"-- {tmp_path / 'run.log'} --", 1)
    assert "INFO imud" not in view and "ready:" in log and "INFO imud.daemon" in log
    assert "== imu0" in view or "waiting for devices" in view
    # until the daemon publishes, the monitor says it is starting, not that there is no daemon
    first = frames[0].split(f"-- {tmp_path / 'run.log'} --", 1)[0]
    assert "connection refused" not in first
    assert "is starting and not publishing yet: its log is below" in first or "link: ok" in first
