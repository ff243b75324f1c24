"""The source has no unused imports or variables, undefined names or syntax errors
(pyflakes' rules, through ruff: F and E9), in the package, the tests and the tools."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_pyflakes_rules_hold():
    ruff = Path(sys.executable).with_name("ruff")
    cmd = [str(ruff) if ruff.exists() else "ruff", "check", "--no-cache", "--select", "F,E9",
           "--output-format", "concise", "imud", "tests", "tools"]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
