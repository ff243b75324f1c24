"""Shared test fixtures: paths to the repository's and ../shared's data, and the CLI."""

import signal
import subprocess
import sys
from pathlib import Path

import pytest


# A runner started in the background (a shell's `cmd &`) ignores SIGINT, and so would
# every child it starts: the Ctrl-C tests need what an interactive shell gives them.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

REPO = Path(__file__).resolve().parent.parent


def pytest_configure(config):
    """Before any test compiles or loads jitted code: drop what numba cached for other
    sources (imud.warm.drop_stale_cache). Once, in the main process, before the workers."""
    if not hasattr(config, "workerinput"):
        from imud.warm import drop_stale_cache   # numba and all jitted modules: ~1 s
        drop_stale_cache()

SHARED = REPO.parent / "shared"
BROAD_DIR = SHARED / "data" / "broad"
XSENS_DIR = SHARED / "data" / "xsens"
# The thesis preset's thresholds are the 1044_0's (0.0027 m/s^2 noise, docs/experiments.md,
# "Thresholds"); the BROAD IMU's 0.07 m/s^2 needs wider ones to come to rest at all
BROAD_THESIS = {"epsilon1": 0.6, "epsilon2": 0.4, "n": 75}


def imud(*args, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    """``python -m imud ARGS...`` as a user would run it, output captured as text."""
    return subprocess.run([sys.executable, "-m", "imud", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, **kw)


def imud_without(blocked, *args, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    """``imud ARGS...`` in a Python where the modules ``blocked`` cannot be imported (as on
    a machine without them installed): each is None in sys.modules before imud starts."""
    code = ("import sys\n"
            f"for m in {list(blocked)!r}: sys.modules[m] = None\n"
            "from imud.cli import main\n"
            "sys.exit(main(sys.argv[1:]))\n")
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, **kw)


def broad_trials() -> list[Path]:
    return sorted(BROAD_DIR.glob("*.hdf5"))


@pytest.fixture
def repo() -> Path:
    return REPO
