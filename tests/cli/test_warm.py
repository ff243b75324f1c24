"""imud warm (imud/cli/warm.py, imud/warm.py): the ahead-of-time compile, the cold-cache
probe of ``imud run``, its compiling child, and the release of LLVM's pages."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import threading
import time

import pytest
from numba import njit

from conftest import imud
from imud import warm as W


def test_warm_prints_each_step_and_compiles_nothing_the_second_time():
    first = imud("warm")
    assert first.returncode == 0, first.stderr
    second = imud("warm")
    assert second.returncode == 0, second.stderr
    lines = second.stdout.splitlines()
    assert lines[0].startswith("imud warm: numba ") and " cache " in lines[0]
    for what, _ in W.STEPS:
        assert f"imud warm: {what} ..." in lines
        assert any(ln.startswith(f"imud warm: {what}: ") and ln.endswith("from the cache")
                   for ln in lines), second.stdout
    assert lines[-1].startswith("imud warm: done in ") and ", 0 functions compiled" in lines[-1]
    assert "done in " in first.stdout.splitlines()[-1]


def test_warm_needs_a_device():
    r = imud("warm", "--devices", "0")
    assert r.returncode == 2
    assert "imud warm: --devices: expected at least 1, got 0" in r.stderr


def _fresh_imud_function():
    """A jitted function numba has not compiled, counted as imud's (not cached: each
    test gets a new one)."""
    def f(x):
        return x * 2.5 + 1.0
    f.__module__ = "imud.test_warm_probe"
    return njit(f)


@pytest.fixture
def one_step(monkeypatch):
    fn = _fresh_imud_function()
    monkeypatch.setattr(W, "STEPS", [("a tiny function", lambda n: fn(float(n)))])
    return fn


def test_probe_stops_before_numba_compiles(one_step):
    with pytest.raises(W.ColdCache, match="imud.test_warm_probe"):
        W.warm(1, probe=True)
    assert not one_step.signatures            # nothing was compiled
    said = []
    report = W.warm(1, say=said.append)
    assert report.compiled == 1 and report.steps[0][2] == 1 and one_step.signatures
    assert said == ["a tiny function ...", said[1]] and said[1].endswith("1 functions compiled")
    assert W.warm(1, probe=True).compiled == 0   # now loaded: the probe passes


def test_ensure_compiled_warns_when_the_child_leaves_nothing_in_the_cache(one_step, monkeypatch,
                                                                          caplog):
    children, real = [], W.warm_in_child

    def child(n, stop=None, argv=None, notify=None, log=None):   # a child that compiles nothing
        children.append(n)
        real(n, stop, [sys.executable, "-c", "pass"], log=log)

    monkeypatch.setattr(W, "warm_in_child", child)
    cfg = type("Cfg", (), {"devices": [object(), object()]})()
    with caplog.at_level(logging.INFO):
        report = W.ensure_compiled(cfg, logging.getLogger("test"))
    assert children == [2]                          # one child, for the config's two devices
    assert report.compiled == 1                      # so the daemon compiled it itself ...
    text = caplog.text
    assert "compiling now in a child process" in text and "imud.test_warm_probe" in text
    assert "numba did not keep what imud warm compiled" in text   # ... and says so
    assert "of LLVM's code released" in text


def test_stop_kills_the_compiling_child_at_once(tmp_path):
    pidfile = tmp_path / "pid"
    argv = [sys.executable, "-c",
            f"import os, time; open({str(pidfile)!r}, 'w').write(str(os.getpid())); time.sleep(60)"]
    stop = threading.Event()
    threading.Timer(0.5, stop.set).start()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        W.warm_in_child(1, stop, argv)
    assert time.monotonic() - t0 < 2.0
    pid = int(pidfile.read_text())
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)                              # killed and reaped


def test_the_childs_lines_go_to_the_log_and_its_pipe_is_closed(monkeypatch, caplog):
    children = []

    class Popen(W.subprocess.Popen):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            children.append(self)

    monkeypatch.setattr(W.subprocess, "Popen", Popen)
    with caplog.at_level(logging.INFO, "test"):
        W.warm_in_child(1, None, [sys.executable, "-c", "print('step one'); print('step two')"],
                        log=logging.getLogger("test"))
    assert [r.getMessage() for r in caplog.records if r.name == "test"] == ["step one", "step two"]
    assert children[0].stdout.closed


def test_a_failing_child_is_an_error():
    from imud.errors import ImudError

    with pytest.raises(ImudError, match="exit status 3"):
        W.warm_in_child(1, None, [sys.executable, "-c", "raise SystemExit(3)"])


RELEASE = """
import numpy as np
from numba import njit
from imud.warm import release_llvm_pages, warm
from imud.core.params import CoreParams
from imud.core.pipeline import Core
from imud.procfs import memory_mib
from imud.schema import N_IN

def file_kib():
    return int(memory_mib()["RssFile"] * 1024)

warm(1)
block = np.random.default_rng(0).normal(size=(500, N_IN))
want = Core(CoreParams(), 100.0).process(block)[0]
before = file_kib()
released = release_llvm_pages()
after = file_kib()
new = njit(lambda x: x * 3.0 + 1.0)(2.0)     # LLVM compiles again: its pages come back
got = Core(CoreParams(), 100.0).process(block)[0]
print(released // 1024, before - after, new, np.array_equal(want, got, equal_nan=True))
"""


def test_release_llvm_pages_unmaps_them_and_numba_still_compiles_and_runs():
    r = subprocess.run([sys.executable, "-c", RELEASE], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    released_kib, dropped_kib, new, same = r.stdout.split()
    assert int(released_kib) > 1024                     # LLVM's code was resident ...
    assert int(dropped_kib) >= 0.9 * int(released_kib)  # ... and is not now
    assert float(new) == 7.0 and same == "True"


def test_the_compiling_child_extends_systemds_start_timeout():
    sent = []
    W.warm_in_child(1, None, [sys.executable, "-c", "import time; time.sleep(0.3)"], sent.append)
    assert len(sent) == 1                      # at once, then every EXTEND_EVERY_S
    extend, status = sent[0].split("\n")
    assert extend == f"EXTEND_TIMEOUT_USEC={int(W.EXTEND_BY_S * 1e6)}"
    assert status.startswith("STATUS=compiling (imud warm) for 0 s")


def test_the_childs_lines_go_through_the_daemons_log(caplog):
    """Under systemd the daemon's log lines carry the journal's priority; the child's must too."""
    with caplog.at_level(logging.INFO, logger="test-child"):
        W.warm_in_child(1, None, [sys.executable, "-c", "print('step one'); print('step two')"],
                        log=logging.getLogger("test-child"))
    assert [r.getMessage() for r in caplog.records if r.name == "test-child"] == ["step one", "step two"]



CALLER = """from numba import njit
from pkg.callee import step

@njit(cache=True)
def run(x):
    return step(x)
"""
CALLEE = """from numba import njit

@njit(cache=True, inline="always")
def step(x):
    return x + {}
"""
RUN = ("import sys; from pathlib import Path; from imud.warm import drop_stale_cache; "
       "drop = sys.argv[1] == 'drop'; removed = drop_stale_cache(Path('pkg').resolve()) if drop else 0; "
       "from pkg.caller import run; print(removed, run(1.0))")


def test_an_edit_of_an_inlined_callee_drops_the_stale_cache(tmp_path):
    """numba checks a cached function against its own file only, so a change in a function it
    inlines from another file (the core's steps in kernel.process_block) loads the old code;
    drop_stale_cache keys the whole cache on all the package's jitted files."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "caller.py").write_text(CALLER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}

    def run(mode, add):
        (pkg / "callee.py").write_text(CALLEE.format(add))
        out = subprocess.run([sys.executable, "-c", RUN, mode], cwd=tmp_path, env=env,
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        removed, value = out.stdout.split()
        return int(removed), float(value)

    assert run("keep", 1.0) == (0, 2.0)
    assert run("keep", 5.0) == (0, 2.0)      # numba's own check: the old code, silently
    removed, value = run("drop", 5.0)
    assert removed > 0 and value == 6.0      # dropped and compiled again
    assert run("drop", 5.0) == (0, 6.0)      # and kept while nothing changes
