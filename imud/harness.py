"""A daemon and other imud processes as real subprocesses, for tests, benchmarks and scripts.

Shipped with imud as numpy.testing is with numpy; imud itself does not use it.
:class:`DaemonProc` runs ``imud run`` on a configuration of its own, its sockets
on free loopback ports, and :func:`start_web` runs ``imud web``. Their children
import the imud this process imported (its directory goes first on their
PYTHONPATH), a worktree's say, not another one installed.

    with DaemonProc.running(tmp, [{"name": "imu0", "kind": "fake", "rate_hz": 250.0}]) as d:
        Control(d.ctl).call("status")
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import yaml

from imud.client import Control
from imud.errors import ImudError

ROOT = str(Path(__file__).resolve().parent.parent)   # the directory imud is imported from
IMUD = (sys.executable, "-m", "imud")


def free_port() -> int:
    """A loopback TCP port free at the moment of asking."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(pred, timeout: float, what: str, every: float = 0.05):
    """pred()'s first true value within ``timeout`` s, polled every ``every`` s;
    AssertionError naming ``what`` otherwise."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = pred()
        if value:
            return value
        time.sleep(every)
    raise AssertionError(f"not within {timeout} s: {what}")


def stop_process(proc: subprocess.Popen, sig: int = signal.SIGTERM, timeout: float = 10.0) -> float:
    """Send ``sig``, wait up to ``timeout`` s, then SIGKILL and wait: the seconds until
    the process was gone (about none if it already was)."""
    t0 = time.monotonic()
    proc.send_signal(sig)    # nothing once it has been waited for
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    return time.monotonic() - t0


def child_env(env: dict | None = None) -> dict:
    """This process's environment with ``env`` over it and this imud first on PYTHONPATH."""
    out = {**os.environ, **(env or {})}
    out["PYTHONPATH"] = os.pathsep.join(p for p in (ROOT, out.get("PYTHONPATH")) if p)
    return out


class DaemonProc:
    """``imud run`` as a subprocess on ``devices`` (entries of the configuration's
    ``devices``), publishing on ``pub`` and answering on ``ctl``, both free loopback
    ports; its configuration (``cfg_path``) and stderr (``stderr_path``) go into ``tmp``;
    ``proc`` is the Popen, ``started`` the time.monotonic() of its start.

    ``daemon``: more keys of the configuration's ``daemon`` section; ``extra``: more
    top-level sections; ``command``: what runs the imud CLI (a test's launcher, say);
    ``env``: variables over this process's.
    """

    def __init__(self, tmp: Path, devices: list[dict], daemon: dict | None = None,
                 extra: dict | None = None, *, command=IMUD, env: dict | None = None):
        self.pub = f"tcp://127.0.0.1:{free_port()}"
        self.ctl = f"tcp://127.0.0.1:{free_port()}"
        cfg = {"devices": devices,
               "daemon": {"pub_endpoint": self.pub, "ctl_endpoint": self.ctl, **(daemon or {})},
               **(extra or {})}
        self.cfg_path = tmp / "imud.yaml"
        self.cfg_path.write_text(yaml.safe_dump(cfg))
        self.stderr_path = tmp / "daemon.stderr"
        self._err = open(self.stderr_path, "wb")
        self.started = time.monotonic()   # before the fork: start times count exec and imports
        self.proc = subprocess.Popen([*command, "run", "-c", str(self.cfg_path)],
                                     stdout=subprocess.DEVNULL, stderr=self._err, env=child_env(env))

    @classmethod
    @contextlib.contextmanager
    def running(cls, *args, **kw):
        """A ready DaemonProc (arguments as the class's), stopped afterwards (for fixtures)."""
        d = cls(*args, **kw)
        try:
            d.wait_ready()
            yield d
        finally:
            d.stop()

    def wait_ready(self, curve=None, timeout: float = 120.0) -> None:
        """Until the control socket answers (devices open, cores compiled); AssertionError
        with the daemon's stderr if it exits or does not answer within ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"daemon exited {self.proc.returncode}: {self.stderr()}")
            try:
                with Control(self.ctl, curve=curve, timeout_ms=500) as ctl:
                    ctl.call("ping")
                return
            except ImudError:
                time.sleep(0.2)
        raise AssertionError(f"daemon not ready in {timeout} s: {self.stderr()}")

    def stderr(self) -> str:
        """What the daemon wrote to stderr so far."""
        if not self._err.closed:
            self._err.flush()
        return self.stderr_path.read_text(errors="replace")

    def stop(self, sig: int = signal.SIGTERM) -> float:
        """SIGTERM (or ``sig``), SIGKILL after 10 s; the seconds until the process was gone."""
        took = stop_process(self.proc, sig)
        self._err.close()
        return took


def start_web(pub: str, log: Path, *args: str):
    """``imud web PUB --port 0 [ARGS]`` as a subprocess, stderr to ``log``; returns it and the
    page URL it printed (AssertionError with its stderr if it prints none within 30 s)."""
    with open(log, "wb") as err:     # the child keeps its own descriptor
        proc = subprocess.Popen([*IMUD, "web", pub, "--port", "0", *args],
                                stdout=subprocess.DEVNULL, stderr=err, env=child_env())
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        m = re.search(r"-> (http://\S+/)", log.read_text(errors="replace"))
        if m:
            return proc, m.group(1)
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    proc.kill()
    proc.wait()
    raise AssertionError(f"imud web did not start: {log.read_text(errors='replace')}")
