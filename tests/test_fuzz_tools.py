"""A bounded run of every fuzz tool (tools/fuzz_*.py, issue 18): zero failures.

The tools run 10**6 cases and more when asked (tools/campaign.py); here each
runs a few hundred, seconds in all, so the campaign stays part of the suite.
The data socket run holds the daemon to a lenient 1 s here (a loaded CI
machine); tools/fuzz_data.py measures the 100 ms target.
"""

from __future__ import annotations

import sys

import pytest
from conftest import REPO

sys.path.insert(0, str(REPO / "tools"))


def assert_clean(result):
    problems = {kind: result.examples[kind] for kind in result.kinds}
    assert result.failures == 0, problems
    print(f"\n[fuzz] {result.line()}")


@pytest.mark.parametrize("tool, n", [("fuzz_config", 600), ("fuzz_recording", 500),
                                     ("fuzz_inputs", 300), ("fuzz_xsens", 500)])
def test_bounded_fuzz_run(tool, n):
    result = __import__(tool).run(n, seed=18)
    assert result.cases >= n
    assert_clean(result)


def test_bounded_control_fuzz_run():
    result = __import__("fuzz_control").run(300, seed=18)
    assert result.cases >= 300
    assert_clean(result)


def test_bounded_data_socket_run():
    """Flood, 1 MiB subscriptions, distinct prefixes, garbage and churn against a real daemon:
    fresh rows go on, memory stays put, the 1 MiB subscriptions are dropped at the door."""
    result = __import__("fuzz_data").run(30000, seconds=2.0, late_ms=1000.0, memory_mb=60.0)
    assert_clean(result)
    f = result.figures
    assert f["flood"]["sent"] >= 1000 and f["flood"]["fresh"] > 0
    assert f["flood"]["last_value_sends"] < 500          # not one round per SUBSCRIBE
    assert f["large"]["sent"] == 38 and f["large"]["rss_peak_mb"] - f["large"]["rss_before_mb"] < 30
    assert f["churn"]["fresh"] > 0
    assert f["distinct"]["sent"] == 3000 and f["distinct"]["subscriptions"] == 0   # none got past the gate
