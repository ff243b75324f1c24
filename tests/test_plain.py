"""imud.plain: one converter of numpy values for YAML and JSON."""

import json
import math

import numpy as np
import yaml

from imud.plain import plain


def test_numpy_becomes_plain_python_and_nan_null_only_when_asked():
    value = {1: np.float32(0.5), "a": np.arange(3), "b": (np.bool_(True), np.int64(7)),
             "c": [np.nan, np.inf, -1.0], "m": np.eye(2)}
    out = plain(value)
    assert out["1"] == 0.5 and type(out["1"]) is float
    assert out["a"] == [0, 1, 2] and all(type(x) is int for x in out["a"])
    assert out["b"] == [True, 7] and type(out["b"][0]) is bool and type(out["b"][1]) is int
    assert math.isnan(out["c"][0]) and out["c"][1:] == [math.inf, -1.0]
    assert out["m"] == [[1.0, 0.0], [0.0, 1.0]]
    yaml.safe_dump(out)                                 # YAML takes it as it is
    finite = plain(value, finite=True)
    assert finite["c"] == [None, None, -1.0]
    assert json.loads(json.dumps(finite, allow_nan=False))["a"] == [0, 1, 2]
    assert plain(np.float64(np.nan), finite=True) is None and plain("text") == "text"


def test_dataclasses_and_sets_become_mappings_and_lists():
    import dataclasses

    @dataclasses.dataclass
    class Info:
        name: str
        rate: np.float64

    assert plain({"d": Info("imu0", np.float64(250.0)), "s": {np.int32(3)}}) == \
        {"d": {"name": "imu0", "rate": 250.0}, "s": [3]}
