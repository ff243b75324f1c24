"""Values as plain Python for YAML and JSON: numpy scalars and arrays become int,
float, bool and lists, tuples and sets lists, dataclasses mappings, mapping keys
strings. One converter for the calibration file (YAML), the wire's JSON payloads,
a recording's header and the experiment tables."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np


def plain(value: Any, finite: bool = False) -> Any:
    """``value`` as plain Python; with ``finite``, NaN and +-inf become None (JSON has no
    such numbers, and the wire's readers take null as "no value")."""
    if isinstance(value, dict):
        return {str(k): plain(v, finite) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [plain(v, finite) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return plain(dataclasses.asdict(value), finite)
    if isinstance(value, np.ndarray):
        return plain(value.tolist(), finite)
    if isinstance(value, np.generic):
        value = value.item()
    if finite and isinstance(value, float) and not math.isfinite(value):
        return None
    return value
