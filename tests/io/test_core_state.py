"""imud.io.core_state: a core's state as a recording's header carries it (docs/recording.md)."""

import base64
import dataclasses
import json
import zlib

import numpy as np
import pytest

from imud.config import load_config
from imud.core.pipeline import Core
from imud.errors import ConfigError
from imud.io.core_state import export_core_state, import_core_state
from imud.schema import IN_ACC, IN_GYR, IN_MAG, IN_T, N_IN

RATE = 250.0


def samples(n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    b = np.zeros((n, N_IN))
    b[:, IN_T] = np.arange(n) / RATE
    b[:, IN_ACC] = [0.1, -0.2, 9.81] + 0.02 * rng.standard_normal((n, 3))
    b[:, IN_ACC.start] += np.where((np.arange(n) // 500) % 2 == 1, 2.0 * np.sin(np.arange(n) / 20.0), 0.0)
    b[:, IN_GYR] = 0.01 * rng.standard_normal((n, 3))
    b[:, IN_MAG] = [20.0, 0.0, -40.0]
    return b


def core() -> Core:
    c = Core(load_config(None).core, RATE)
    c.set_runtime_gyro_bias([1e-3, -2e-3, 3e-4])   # the calibration as applied travels too
    return c


def test_a_saved_state_through_json_continues_bit_for_bit():
    b = samples(3000)
    whole, _ = core().process(b)
    first = core()
    first.process(b[:1700])                        # inside a motion: the zv buffer holds samples
    saved = json.loads(json.dumps(export_core_state(first)))
    assert json.dumps(export_core_state(first)) == json.dumps(saved)   # the same bytes each time
    other = Core(load_config(None).core, RATE)     # no runtime bias: it comes with the state
    import_core_state(other, saved)
    assert np.array_equal(other.arrays.calib, first.arrays.calib)
    rest, _ = other.process(b[1700:])
    assert np.array_equal(rest, whole[1700:], equal_nan=True)
    assert saved["params"] == json.loads(json.dumps(dataclasses.asdict(first.params)))


def _forged(**arrays_change):
    saved = export_core_state(core())
    saved["arrays"].update(arrays_change)
    return saved


@pytest.mark.parametrize("saved, match", [
    ([], "not a saved core state"),
    ({"format": 2, "arrays": {}}, "not a saved core state"),
    ({**export_core_state(core()), "rate_hz": 100.0}, "saved at 100.0 Hz"),
    (_forged(state={"dtype": "<f8", "shape": [1], "data": ""}), "state was saved as"),
    (_forged(calib=None), "calib was saved as"),
])
def test_what_does_not_fit_is_named_and_nothing_changes(saved, match):
    c = core()
    c.process(samples(600))
    before = c.get_state(calibration=True)
    with pytest.raises(ConfigError, match=match):
        import_core_state(c, saved)
    after = c.get_state(calibration=True)
    assert all(before[k].tobytes() == after[k].tobytes() for k in before)


def test_a_deflate_bomb_stops_at_the_arrays_size():
    good = export_core_state(core())
    entry = dict(good["arrays"]["zv_buffer"])
    entry["data"] = base64.b64encode(zlib.compress(bytes(200_000_000))).decode()   # 200 MB inflated
    bad = {**good, "arrays": {**good["arrays"], "zv_buffer": entry}}
    with pytest.raises(ConfigError, match="zv_buffer: unreadable"):
        import_core_state(core(), bad)
