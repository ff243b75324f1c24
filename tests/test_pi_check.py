"""tools/pi_check.sh (the arm64 check, too slow for the suite) parses and follows
docs/install-pi.md: every installation command of the docs is, word for word and in
the same order, a ``doc '...'`` line the script runs in the arm64 root or a
``skip '...' 'why'`` line for what a chroot cannot do."""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys

import yaml

from conftest import REPO
from imud.harness import free_port

SCRIPT = REPO / "tools" / "pi_check.sh"
DOCS = REPO / "docs" / "install-pi.md"


def docs_commands(text: str) -> list[str]:
    """The commands of the ``sh`` blocks of sections 1 to 7 and the first block of
    "Checking the unit": continuation lines joined, comments dropped."""
    sections = re.split(r"^## ", text, flags=re.M)
    blocks = []
    for sec in sections:
        title = sec.split("\n", 1)[0]
        found = re.findall(r"^```sh\n(.*?)^```", sec, flags=re.M | re.S)
        if re.match(r"[1-7]\. ", title):
            blocks += found
        elif title.startswith("Checking the unit"):
            blocks += found[:1]
    commands = []
    for block in blocks:
        for line in block.replace("\\\n", " ").splitlines():
            line = re.sub(r"\s+#.*$", "", line).strip()   # "cmd   # comment"
            if line and not line.startswith("#"):
                commands.append(" ".join(line.split()))
    return commands


def script_commands(text: str) -> list[tuple[str, str]]:
    """(doc|skip, command) of the script's doc and skip lines, in order."""
    out = []
    for line in text.splitlines():
        if re.match(r"(doc|skip) ['\"]", line):
            words = shlex.split(line)
            out.append((words[0], " ".join(words[1].split())))
    return out


def test_script_parses():
    bash = shutil.which("bash")
    r = subprocess.run([bash, "-n", str(SCRIPT)], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr


def test_script_runs_every_install_command_of_the_docs_in_order():
    docs = docs_commands(DOCS.read_text())
    script = script_commands(SCRIPT.read_text())
    assert len(docs) > 20, docs     # sections 1-7 were found
    assert [c for _, c in script] == docs
    run = {c for kind, c in script if kind == "doc"}
    # what makes it a check of the installation, not of a list of skips
    for needed in ("sudo /opt/imud/.venv/bin/pip install '/opt/imud[daemon,phidgets]'",
                   "sudo -u imud NUMBA_CACHE_DIR=/var/cache/imud/numba /opt/imud/.venv/bin/imud "
                   "warm -c /etc/imud/imud.yaml",
                   "systemd-analyze verify /etc/systemd/system/imud.service"):
        assert needed in run


def test_every_skip_says_why():
    for line in SCRIPT.read_text().splitlines():
        if re.match(r"skip ['\"]", line):
            words = shlex.split(line)
            assert len(words) == 3 and len(words[2]) > 10, line


def test_the_warm_step_uses_the_units_cache_and_user():
    unit = (REPO / "systemd" / "imud.service").read_text()
    assert "Environment=NUMBA_CACHE_DIR=%C/imud/numba" in unit and "User=imud" in unit
    assert any(c.startswith("sudo -u imud NUMBA_CACHE_DIR=/var/cache/imud/numba ")
               and " warm " in c for c in docs_commands(DOCS.read_text()))


def test_the_arm64_test_subset_exists():
    m = re.search(r"^TESTS=\((.*?)\)", SCRIPT.read_text(), flags=re.M | re.S)
    files = m.group(1).split()
    assert files and all((REPO / f).is_file() for f in files), files
    assert "tests/core/test_replay_digest.py" in files


def _checker(tmp_path, command, seconds=2.0):
    port = [free_port() for _ in range(2)]
    notify = tmp_path / "notify"
    argv = [sys.executable, str(REPO / "tools" / "pi_check_daemon.py"),
            "--pub", f"tcp://127.0.0.1:{port[0]}", "--ctl", f"tcp://127.0.0.1:{port[1]}",
            "--notify", str(notify), "--seconds", str(seconds), "--watchdog", "2",
            "--ready-timeout", "240", "--log", str(tmp_path / "daemon.log"), "--"]
    cfg = tmp_path / "imud.yaml"
    cfg.write_text(yaml.safe_dump({
        "devices": [{"name": "imu0", "kind": "fake", "rate_hz": 250.0}],
        "daemon": {"pub_endpoint": f"tcp://127.0.0.1:{port[0]}",
                   "ctl_endpoint": f"tcp://127.0.0.1:{port[1]}"}}))
    env = {**os.environ, "NOTIFY_SOCKET": str(notify), "WATCHDOG_USEC": "2000000"}
    return subprocess.run(argv + [a.format(cfg=cfg) for a in command], capture_output=True,
                          text=True, timeout=400, env=env)


def test_the_daemon_checker_passes_a_running_daemon(tmp_path):
    r = _checker(tmp_path, [sys.executable, "-m", "imud", "run", "-c", "{cfg}"])
    assert r.returncode == 0, r.stdout + r.stderr + (tmp_path / "daemon.log").read_text()
    for name in ("READY=1 within TimeoutStartSec", "imud/imu0/orientation: sequence without a gap",
                 "orientation: unit quaternions", "control: status", "watchdog pings within",
                 "SIGTERM: STOPPING=1 and exit status 0"):
        assert f"check: ok   {name}" in r.stdout, r.stdout
    summary = json.loads(r.stdout.splitlines()[-1].removeprefix("summary: "))
    assert summary["failed"] == [] and summary["daemon_memory_mib"]["rss"] > 0


def test_the_daemon_checker_fails_a_daemon_that_never_gets_ready(tmp_path):
    r = _checker(tmp_path, [sys.executable, "-c", "raise SystemExit(1)"])
    assert r.returncode == 1
    assert "check: FAIL READY=1 within TimeoutStartSec: exit status 1" in r.stdout
