"""``python tests/daemon/launch.py run -c CFG``: the imud CLI, with kind "fake"
played by tests/daemon/testdev.py when IMUD_TESTDEV is set (scripted faults)."""

import dataclasses
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
# testdev beside this file, and this checkout's imud before an installed one: run as a
# script, Python puts only this folder on the path, so a worktree's run would import the
# editable install's imud
sys.path[:0] = [HERE, os.path.dirname(os.path.dirname(HERE))]

from imud.config import DEVICE_KINDS  # noqa: E402

if "IMUD_TESTDEV" in os.environ:
    DEVICE_KINDS["fake"] = dataclasses.replace(DEVICE_KINDS["fake"], driver="testdev:TestDevice")

from imud.cli import main  # noqa: E402

raise SystemExit(main())
