"""imud.procfs and imud.harness on real child processes (DaemonProc: tests/daemon)."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from imud import procfs
from imud.harness import ROOT, child_env, free_port, stop_process, wait_for

# waits for a line, burns CPU for 0.5 s, says so, and sleeps
BURNER = """
import sys, time
sys.stdin.readline()
end = time.process_time() + 0.5
while time.process_time() < end:
    pass
print("burnt", flush=True)
time.sleep(60)
"""


def child(code: str) -> subprocess.Popen:
    """A Python child with its stdin and stdout piped; ``with`` closes the pipes."""
    return subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)


def test_procfs_reads_a_child_s_memory_and_cpu():
    with child(BURNER) as p:
        try:
            mem = procfs.memory_mib(p.pid)
            assert set(mem) == set(procfs.MEMORY_KEYS)
            assert 0 < mem["VmRSS"] <= mem["VmHWM"]
            mapped = procfs.mapped_memory_mib(p.pid)
            assert mapped["VmRSS"] > 0
            assert mapped["RssAnon"] + mapped["RssFile"] == pytest.approx(mapped["VmRSS"])
            cpu0 = procfs.cpu_seconds(p.pid)
            p.stdin.write("go\n")
            p.stdin.flush()
            assert p.stdout.readline() == "burnt\n"
            assert procfs.cpu_seconds(p.pid) - cpu0 >= 0.4
            # its main thread (tid = pid) did the burning
            assert procfs.cpu_seconds(p.pid, thread=p.pid) - cpu0 >= 0.4
        finally:
            stop_process(p)
    assert procfs.memory_mib(p.pid) == {} and procfs.mapped_memory_mib(p.pid) == {}
    with pytest.raises(OSError):
        procfs.cpu_seconds(p.pid)


def test_procfs_reads_this_process_by_default():
    assert procfs.memory_mib()["VmRSS"] > 0
    t0 = procfs.cpu_seconds()
    end = time.process_time() + 0.05
    while time.process_time() < end:
        pass
    assert procfs.cpu_seconds() > t0


def test_stop_process_kills_what_ignores_sigterm_after_the_timeout():
    with child("import signal, time\nsignal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
               "print('ready', flush=True)\ntime.sleep(60)") as p:
        assert p.stdout.readline() == "ready\n"      # the handler is set
        took = stop_process(p, timeout=0.5)
    assert p.returncode == -signal.SIGKILL and 0.5 <= took < 5


def test_stop_process_waits_for_what_exits_on_the_signal():
    with child("import time\ntime.sleep(60)") as p:
        took = stop_process(p, timeout=5)
        assert p.returncode == -signal.SIGTERM and took < 5
        assert stop_process(p) < 0.1                 # gone already: nothing to do
    with child("import time\ntime.sleep(60)") as p:
        stop_process(p, signal.SIGUSR1, timeout=5)
    assert p.returncode == -signal.SIGUSR1


def test_free_port_is_bindable():
    port = free_port()
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))


def test_wait_for_returns_the_first_true_value_or_says_what_did_not_come():
    calls = iter([0, None, "yes"])
    assert wait_for(lambda: next(calls), 5, "a yes", every=0.01) == "yes"
    with pytest.raises(AssertionError, match="not within 0.05 s: never"):
        wait_for(lambda: False, 0.05, "never", every=0.01)


def test_children_import_this_imud():
    # -S: no site-packages, so no editable install finds imud for the child; only PYTHONPATH can
    out = subprocess.run([sys.executable, "-S", "-c", "import imud; print(imud.__file__)"], cwd="/",
                         env=child_env(), capture_output=True, text=True, check=True).stdout
    assert Path(out.strip()) == Path(ROOT) / "imud" / "__init__.py"
