"""Start the daemon (and imud web) as real subprocesses on free loopback ports: imud.harness,
with the daemon run by launch.py, which plays kind "fake" with testdev.py when given a script."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from imud import harness

HERE = Path(__file__).resolve().parent
LAUNCH = HERE / "launch.py"


class DaemonProc(harness.DaemonProc):
    """harness.DaemonProc run by LAUNCH; ``script``: per device name, the scripted faults of
    tests/daemon/testdev.py (IMUD_TESTDEV), which then plays the fake devices."""

    def __init__(self, tmp: Path, devices: list[dict], daemon: dict | None = None,
                 extra: dict | None = None, *, script: dict | None = None):
        super().__init__(tmp, devices, daemon, extra, command=(sys.executable, str(LAUNCH)),
                         env=None if script is None else {"IMUD_TESTDEV": json.dumps(script)})


running_daemon = DaemonProc.running


def run_cli(args: list[str], env_extra: dict | None = None, timeout: float = 60):
    env = {**os.environ, **(env_extra or {})}
    return subprocess.run([sys.executable, str(LAUNCH), *args], capture_output=True, text=True,
                          env=env, timeout=timeout)
