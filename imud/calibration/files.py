"""Calibration files: YAML with sensor serial, date, method, constants, quality.

A configuration references one file (``core.calibration: path``); each
``imud calibrate`` procedure writes (or updates) its own section of it::

    format: imud-calibration/1
    serial: "123456"                # the sensor the constants belong to
    date: "2026-12-14T08:00:00Z"    # UTC, of the last procedure written
    method: "offsets: ..."          # one line per procedure
    note: "..."                     # what the constants are specific to
    gravity: 9.82872                # m/s^2, reference |g| (eq. 4.2)
    offset_model:                   # eqs. 4.3-4.5 per axis, quadrants of Table 4.3
      x:
        1: {alpha: -0.156, beta: 7890.0, gamma: 47700.0}   # m/s^2, deg, deg
        ...                         # all 8 quadrants; .inf or null: term absent
    gyro_bias: [0.001, -0.002, 0.0] # rad/s
    mag:
      hard_iron: [12.0, -3.0, 40.0] # uT
      soft_iron: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    quality: {...}                  # per procedure: figures of merit

Every error is a ConfigError naming the file and the key.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from imud.core.calibration import Calibration
from imud.core.offset_model import no_offset_params
from imud.config import read_yaml
from imud.errors import ConfigError
from imud.plain import plain

FORMAT = "imud-calibration/1"
AXES = ("x", "y", "z")
TERMS = ("alpha", "beta", "gamma")
TOP_KEYS = ("format", "serial", "date", "method", "note", "gravity", "offset_model",
            "gyro_bias", "mag", "quality")


# --------------------------------------------------------------------------- load


def load_calibration(path: str | Path) -> Calibration:
    """Read and validate a calibration file (ConfigError naming file and key)."""
    return calibration_from_dict(read_yaml(path, " calibration"), str(path))


def calibration_for(params) -> Calibration | None:
    """The calibration file the core parameters name (``core.calibration``), or None.
    A relative path was made absolute against its configuration file when that was
    loaded (imud.config.load_config); given here directly, it is relative to the
    working directory."""
    return load_calibration(params.calibration) if params.calibration else None


def calibration_from_dict(data: Any, src: str = "<dict>") -> Calibration:
    if not isinstance(data, dict):
        raise ConfigError(f"{src}: top level must be a mapping of calibration keys")
    for key in data:
        if key not in TOP_KEYS:
            raise ConfigError(f"{src}: {key}: unknown key (known: {', '.join(TOP_KEYS)})")
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise ConfigError(f"{src}: format: expected {FORMAT!r}, got {fmt!r}")
    cal = Calibration()
    for key in ("serial", "date", "method", "note"):
        value = data.get(key, "")
        if value is None:
            value = ""
        if not isinstance(value, (str, int)) or isinstance(value, bool):
            raise ConfigError(f"{src}: {key}: expected a string, got {value!r}")
        setattr(cal, key, str(value))
    if data.get("gravity") is not None:
        g = _number(data["gravity"], src, "gravity")
        if not 9.0 <= g <= 10.7:
            raise ConfigError(f"{src}: gravity: expected |g| in m/s^2 between 9.0 and 10.7, got {g!r}")
        cal.gravity = g
    if data.get("offset_model") is not None:
        cal.offset_model = _offset_model(data["offset_model"], src)
    if data.get("gyro_bias") is not None:
        cal.gyro_bias = _vector(data["gyro_bias"], src, "gyro_bias")
        if np.any(np.abs(cal.gyro_bias) > 1.0):
            raise ConfigError(f"{src}: gyro_bias: expected rad/s (|bias| < 1 rad/s), "
                              f"got {data['gyro_bias']!r}; degrees per second?")
    if data.get("mag") is not None:
        cal.mag_hard_iron, cal.mag_soft_iron = _mag(data["mag"], src)
    quality = data.get("quality") or {}
    if not isinstance(quality, dict):
        raise ConfigError(f"{src}: quality: expected a mapping, got {quality!r}")
    cal.quality = quality
    return cal


def _number(value: Any, src: str, key: str, allow_inf: bool = False) -> float:
    if value is None and allow_inf:
        return math.inf
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{src}: {key}: expected a number, got {value!r}")
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise ConfigError(f"{src}: {key}: expected a finite number, got {value!r}")
    return value


def _vector(value: Any, src: str, key: str) -> np.ndarray:
    if not isinstance(value, list) or len(value) != 3:
        raise ConfigError(f"{src}: {key}: expected a list of 3 numbers, got {value!r}")
    return np.array([_number(v, src, f"{key}[{i}]") for i, v in enumerate(value)])


def _offset_model(value: Any, src: str) -> np.ndarray:
    if not isinstance(value, dict):
        raise ConfigError(f"{src}: offset_model: expected a mapping of axes x, y, z")
    params = no_offset_params()
    for key in value:
        if key not in AXES:
            raise ConfigError(f"{src}: offset_model.{key}: unknown axis (known: x, y, z)")
    for a, axis in enumerate(AXES):
        quads = value.get(axis)
        where = f"offset_model.{axis}"
        if not isinstance(quads, dict):
            raise ConfigError(f"{src}: {where}: expected a mapping of quadrants 1..8 "
                              f"(Table 4.3), got {quads!r}")
        keys = {int(k) if isinstance(k, (int, str)) and str(k).isdigit() else k for k in quads}
        if keys != set(range(1, 9)):
            raise ConfigError(f"{src}: {where}: expected quadrants 1..8 (Table 4.3), "
                              f"got {sorted(map(str, quads))}")
        for k, terms in quads.items():
            q = int(k)
            qwhere = f"{where}.{q}"
            if not isinstance(terms, dict) or set(terms) != set(TERMS):
                raise ConfigError(f"{src}: {qwhere}: expected {{alpha: m/s^2, beta: deg, "
                                  f"gamma: deg}}, got {terms!r}")
            params[a, q - 1, 0] = _number(terms["alpha"], src, f"{qwhere}.alpha")
            for j, term in ((1, "beta"), (2, "gamma")):
                v = _number(terms[term], src, f"{qwhere}.{term}", allow_inf=True)
                if v == 0.0:
                    raise ConfigError(f"{src}: {qwhere}.{term}: 0 is not allowed (the term "
                                      f"is angle/{term}); use .inf for an absent term")
                params[a, q - 1, j] = v
    return params


def _mag(value: Any, src: str) -> tuple[np.ndarray | None, np.ndarray | None]:
    if not isinstance(value, dict) or not set(value) <= {"hard_iron", "soft_iron"}:
        raise ConfigError(f"{src}: mag: expected a mapping with hard_iron (uT) and soft_iron, "
                          f"got {value!r}")
    hard = _vector(value["hard_iron"], src, "mag.hard_iron") if value.get("hard_iron") is not None else None
    soft = None
    if value.get("soft_iron") is not None:
        rows = value["soft_iron"]
        if not isinstance(rows, list) or len(rows) != 3:
            raise ConfigError(f"{src}: mag.soft_iron: expected a 3x3 matrix (3 lists of 3), got {rows!r}")
        soft = np.array([_vector(r, src, f"mag.soft_iron[{i}]") for i, r in enumerate(rows)])
        if abs(np.linalg.det(soft)) < 1e-9:
            raise ConfigError(f"{src}: mag.soft_iron: matrix is singular")
    return hard, soft


# --------------------------------------------------------------------------- save


def save_calibration(path: str | Path, cal: Calibration) -> Path:
    """Write ``cal`` as YAML, atomically (a failure never leaves half a file)."""
    path = Path(path)
    text = calibration_to_yaml(cal)
    calibration_from_dict(yaml.safe_load(text), str(path))  # never write what we cannot read
    directory = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=directory)
        # mkstemp makes the file 0600; a calibration is read by the service user too,
        # so it gets the mode any new file of this process gets (0666 less the umask)
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write calibration: {exc.strerror}") from None
    return path


def _umask() -> int:
    mask = os.umask(0o022)   # the only way to read it is to set it: put it back at once
    os.umask(mask)
    return mask


def _num(x: float) -> str:
    x = float(x)
    if math.isinf(x):
        return ".inf" if x > 0 else "-.inf"
    return repr(x)


def _q(s: str) -> str:
    return yaml.safe_dump(str(s), default_style='"', width=10**6).strip().removesuffix("...").strip()


def calibration_to_yaml(cal: Calibration) -> str:
    lines = ["# imud sensor calibration (imud calibrate); units: m/s^2, deg, rad/s, uT",
             f"format: {FORMAT}",
             f"serial: {_q(cal.serial)}",
             f"date: {_q(cal.date)}",
             f"method: {_q(cal.method)}"]
    if cal.note:
        lines.append(f"note: {_q(cal.note)}")
    if cal.gravity is not None:
        lines.append(f"gravity: {_num(cal.gravity)}  # m/s^2, reference |g| (sec. 3.4.2, eq. 4.2)")
    if cal.offset_model is not None:
        params = np.asarray(cal.offset_model, float)
        if params.shape != (3, 8, 3):
            raise ConfigError(f"offset_model: expected shape (3, 8, 3), got {params.shape}")
        lines.append("offset_model:  # eqs. 4.3-4.5; quadrants of Table 4.3; alpha m/s^2, "
                     "beta and gamma deg (.inf: term absent)")
        for a, axis in enumerate(AXES):
            lines.append(f"  {axis}:")
            for q in range(8):
                al, be, ga = params[a, q]
                lines.append(f"    {q + 1}: {{alpha: {_num(al)}, beta: {_num(be)}, gamma: {_num(ga)}}}")
    if cal.gyro_bias is not None:
        b = np.asarray(cal.gyro_bias, float)
        lines.append(f"gyro_bias: [{', '.join(map(_num, b))}]  # rad/s, subtracted from gyr")
    if cal.mag_hard_iron is not None or cal.mag_soft_iron is not None:
        lines.append("mag:  # m' = soft_iron @ (m - hard_iron)")
        if cal.mag_hard_iron is not None:
            lines.append(f"  hard_iron: [{', '.join(map(_num, cal.mag_hard_iron))}]  # uT")
        if cal.mag_soft_iron is not None:
            rows = ", ".join(f"[{', '.join(map(_num, r))}]" for r in np.asarray(cal.mag_soft_iron))
            lines.append(f"  soft_iron: [{rows}]")
    if cal.quality:
        body = yaml.safe_dump({"quality": plain(cal.quality)}, default_flow_style=None,
                              sort_keys=False, width=100)
        lines.append(body.rstrip())
    return "\n".join(lines) + "\n"


def store_gravity(path: str | Path, gravity: float, when: str) -> Path:
    """Write a |g| learned at rest (sec. 3.4.2) into the calibration file ``path``,
    keeping its other sections; ``when`` (UTC) dates it."""
    old = load_calibration(path)
    new = Calibration(date=when, gravity=float(gravity),
                      method="gravity: learned at rest by the core (sec. 3.4.2)",
                      quality={"gravity_learned": {"m_s2": float(gravity), "date": when}})
    return save_calibration(path, merge_calibration(old, new))


def merge_calibration(old: Calibration, new: Calibration) -> Calibration:
    """``old`` with the sections ``new`` determined replaced (for updating one file)."""
    out = Calibration(serial=new.serial or old.serial, date=new.date or old.date,
                      note=new.note or old.note)
    for name in ("offset_model", "gyro_bias", "mag_hard_iron", "mag_soft_iron", "gravity"):
        value = getattr(new, name)
        setattr(out, name, value if value is not None else getattr(old, name))
    methods = {}
    for line in (old.method.split("; ") if old.method else []) + (new.method.split("; ") if new.method else []):
        key = line.split(":", 1)[0]
        methods[key] = line
    out.method = "; ".join(methods.values())
    out.quality = {**old.quality, **new.quality}
    return out
