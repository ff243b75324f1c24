"""Under systemd: READY, watchdog pings at half WATCHDOG_USEC, STOPPING; journald log lines."""

from __future__ import annotations

import socket
import time

from helpers import DaemonProc


def test_notify_watchdog_and_journal_format(tmp_path, monkeypatch):
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(0.1)
    monkeypatch.setenv("NOTIFY_SOCKET", path)
    monkeypatch.setenv("WATCHDOG_USEC", "200000")
    monkeypatch.setenv("INVOCATION_ID", "0123456789abcdef")
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    d = DaemonProc(tmp_path, [{"name": "imu0", "kind": "fake", "rate_hz": 100.0}], script={"imu0": {}})
    got: list[str] = []

    def drain(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                got.append(sock.recv(4096).decode())
            except socket.timeout:
                pass

    try:
        d.wait_ready()
        drain(1.0)
        took = d.stop()
        drain(0.3)
    finally:
        sock.close()
        if d.proc.poll() is None:
            d.stop()
    # with a cold numba cache (jitted code just edited) the daemon compiles first and asks
    # systemd for time while it does (imud/warm.py): those come before READY
    got = [m for m in got if not m.startswith("EXTEND_TIMEOUT_USEC=")]
    assert got[0] == "READY=1"
    assert 5 <= got.count("WATCHDOG=1") <= 40   # every 0.1 s while running
    assert got[-1] == "STOPPING=1"
    assert took < 1.0
    lines = [ln for ln in d.stderr().splitlines() if ln]
    assert lines and all(ln.startswith(("<6>", "<4>", "<7>")) for ln in lines), lines[:3]
    assert any(ln.startswith("<6>imud.daemon: ready") for ln in lines)
    assert not any(ln[3:7].isdigit() for ln in lines)  # no timestamps: journald adds its own
