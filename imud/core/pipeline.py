"""Core: the Python face of the jitted pipeline (imud/core/kernel.py), one per device.

``Core(params, rate_hz, calibration)`` validates everything once and builds
the kernel's records (imud/core/records.py): parameters, coefficients,
calibration, state, and the two buffers whose length parameters set (the
motion detector's window, the zero-velocity buffer). All state lives in those
arrays, so processing a recording in one call or in blocks of any size gives
bit-identical output, and ``get_state``/``set_state``/``reset`` work on them
in place (VQF's getState/setState/resetState are the model).

``arrays`` is what the jitted consumer (imud/consumer.py) runs the kernel on;
``generation`` changes whenever one of those arrays had to be replaced (a
run-time parameter change that grows a buffer), so the consumer knows to take
them again.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from imud import schema as L
from imud.core import records as R
from imud.core.integration import ZV_COLS
from imud.core.kernel import core_step
from imud.core.offset_model import check_params
from imud.core.params import CoreParams
from imud.core.vqf import vqf_reset
from imud.core.vqf_params import VQF_COEFFS, VQF_PARAMS, VQF_STATE, vqf_coefficients, vqf_params
from imud.errors import ConfigError
from imud.settings import replace_validated

# settings a running core cannot take: they need another calibration or device
FIXED_AT_START = ("calibration",)
# what get_state copies and set_state restores
STATE_ARRAYS = ("state", "win_values", "win_suffix", "zv_buffer", "vqf_state")


class CoreArrays(NamedTuple):
    """The arrays of one core, in the order imud.core.kernel.core_step takes them."""

    params: np.ndarray       # (1,) records.PARAMS
    coeffs: np.ndarray       # (1,) records.COEFFS
    calib: np.ndarray        # (1,) records.CALIB
    state: np.ndarray        # (1,) records.STATE
    win_values: np.ndarray   # (3, n) the window's current block (imud.core.window)
    win_suffix: np.ndarray   # (6, n + 1) suffix max/min of its previous block
    zv_buffer: np.ndarray    # (zv_buffer * rate, ZV_COLS) velocities of the motion (integration)
    vqf_params: np.ndarray   # (1,) vqf_params.VQF_PARAMS: the VQF estimator (imud.core.vqf)
    vqf_coeffs: np.ndarray   # (1,) vqf_params.VQF_COEFFS
    vqf_state: np.ndarray    # (1,) vqf_params.VQF_STATE


class Core:
    """The numerical pipeline of one device.

    ``calibration`` (imud.core.calibration.Calibration or None): its gyro
    bias (rad/s) and magnetometer hard/soft iron (uT, 1) are applied to each
    block before the kernel (gyr - bias, S (mag - h)); its offset model
    (sec. 4.1.2) is used with ``offset_mode: model``, together with its
    reference gravity (m/s^2): |g| is then held there instead of re-learned
    at each rest; without one it is re-learned as |mean acc - model offset|.
    Otherwise its gravity is the |g| until the first rest re-learns it.
    Raises ConfigError for anything that does not fit (exit 2).
    """

    def __init__(self, params: CoreParams, rate_hz: float, calibration=None):
        if isinstance(rate_hz, bool) or not (isinstance(rate_hz, (int, float)) and
                                             L.RATE_MIN <= rate_hz <= L.RATE_MAX):
            raise ConfigError(f"rate_hz must be a sample rate of {L.RATE_MIN:g} to "
                              f"{L.RATE_MAX:g} Hz, got {rate_hz!r}")
        self.rate_hz = float(rate_hz)
        self.calibration = calibration
        self._gravity_ref = _gravity_ref(calibration)
        self._has_model = getattr(calibration, "offset_model", None) is not None
        self._params = self._checked(params)
        self._arrays = CoreArrays(np.zeros(1, R.PARAMS), np.zeros(1, R.COEFFS),
                                  np.zeros(1, R.CALIB), np.zeros(1, R.STATE),
                                  *self._buffers(self._params), np.zeros(1, VQF_PARAMS),
                                  np.zeros(1, VQF_COEFFS), np.zeros(1, VQF_STATE))
        if self._has_model:
            calibration.offset_model = check_params(calibration.offset_model)
        R.fill_calib(self._arrays.calib[0], calibration)
        self._fill(self._params)
        self.generation = 0
        self.reset()

    # ---- parameters
    @property
    def params(self) -> CoreParams:
        return self._params

    def _checked(self, params: CoreParams) -> CoreParams:
        if not isinstance(params, CoreParams):
            raise ConfigError(f"core parameters: expected CoreParams, got {type(params).__name__}")
        if params.offset_mode == "model" and not self._has_model:
            raise ConfigError("core.offset_mode: 'model' needs a calibration with an offset model "
                              "(core.calibration)")
        return params

    def validate(self, changes: dict, where: str = "core", source: str = "<runtime>") -> CoreParams:
        """The parameters after ``changes``, validated (ConfigError); nothing is changed."""
        if not isinstance(changes, dict):
            raise ConfigError(f"{source}: {where}: expected a mapping of core settings, got {changes!r}")
        for key in FIXED_AT_START:
            if key in changes and changes[key] != getattr(self._params, key):
                raise ConfigError(f"{source}: {where}.{key}: cannot be changed at run time "
                                  "(restart the device)")
        return self._checked(replace_validated(self._params, changes, where, source))

    def set_params(self, params: CoreParams) -> list[str]:
        """Take validated parameters (``validate``) at run time; state is kept.

        A new ``n`` clears the motion detector's window (a motion in progress
        then needs n new samples before rest can be declared); a new ``frame``
        or ``propagation`` applies from the next sample on; a new ``robot_heading``
        (or ``initial_yaw``) anchors the next motion start. Returns the names
        of the buffers that had to grow (``generation`` then changes).
        """
        params = self._checked(params)
        old = self._params
        self._fill(params)
        self._params = params
        if params.offset_mode == "model" and old.offset_mode != "model" and self._gravity_ref is not None:
            self._arrays.state[0]["gravity"] = self._gravity_ref
        if (params.initial_yaw, params.robot_heading) != (old.initial_yaw, old.robot_heading):
            self._arrays.state[0]["heading_set"] = 0   # a new heading anchors the next motion start
        grown = []
        wv, ws, zvb = self._arrays.win_values, self._arrays.win_suffix, self._arrays.zv_buffer
        n = R.window_samples(params, self.rate_hz)
        if n != R.window_samples(old, self.rate_hz):
            wv, ws = self._window(n)
            self._arrays.state[0]["win_pos"] = 0
            self._arrays.state[0]["win_count"] = 0
            grown.append("window")
        cap = self._zv_capacity(params)
        if cap != zvb.shape[0]:
            new = np.zeros((cap, ZV_COLS))
            m = min(cap, zvb.shape[0])
            new[:m] = zvb[:m]
            zvb = new
            grown.append("zv_buffer")
        if grown:
            self._arrays = self._arrays._replace(win_values=wv, win_suffix=ws, zv_buffer=zvb)
            self.generation += 1
        return grown

    def _fill(self, params: CoreParams) -> None:
        a = self._arrays
        R.fill_params(a.params[0], params)
        R.fill_coeffs(a.coeffs[0], params, self.rate_hz, self._gravity_ref)
        a.vqf_params[0] = vqf_params(tau_acc=params.vqf_tau_acc, tau_mag=params.vqf_tau_mag,
                                     tau_acc_rest=params.vqf_tau_acc_rest,
                                     motion_bias_est=params.vqf_motion_bias,
                                     rest_bias_est=params.vqf_rest_bias,
                                     mag_dist_rejection=params.vqf_mag_rejection)[0]
        a.vqf_coeffs[0] = vqf_coefficients(a.vqf_params, 1.0 / self.rate_hz)[0]

    def _zv_capacity(self, params: CoreParams) -> int:
        return int(math.ceil(params.zv_buffer * self.rate_hz))

    def _buffers(self, params: CoreParams):
        return (*self._window(R.window_samples(params, self.rate_hz)),
                np.zeros((self._zv_capacity(params), ZV_COLS)))

    @staticmethod
    def _window(n: int):
        ws = np.empty((6, n + 1))
        ws[:3] = -np.inf
        ws[3:] = np.inf
        return np.zeros((3, n)), ws

    # ---- state
    @property
    def arrays(self) -> CoreArrays:
        return self._arrays

    def reset(self) -> None:
        """Back to the initial state, counters too, in place."""
        a = self._arrays
        a.state[0] = 0
        s = a.state[0]
        s["qf"][0] = 1.0
        s["q"][0] = 1.0
        s["gravity"] = a.coeffs[0]["gravity_start"]
        s["last_row"][:] = 0.0
        for name in ("t", "qw", "qx", "qy", "qz", "roll", "pitch", "yaw", "fqw", "fqx", "fqy", "fqz"):
            s["last_row"][L.OUT[name]] = np.nan
        a.win_values[:] = 0.0
        a.win_suffix[:3] = -np.inf
        a.win_suffix[3:] = np.inf
        a.zv_buffer[:] = 0.0
        vqf_reset(a.vqf_params[0], a.vqf_coeffs[0], a.vqf_state[0])

    def get_state(self, calibration: bool = False) -> dict[str, np.ndarray]:
        """A copy of the whole state: the STATE record, the two buffers and VQF's state;
        with ``calibration``, the calibration as applied too ("calib": with a gyro bias
        captured at run time), as a recording saves it (imud.io.core_state)."""
        a = self._arrays
        names = ("calib", *STATE_ARRAYS) if calibration else STATE_ARRAYS
        return {name: _exact_copy(getattr(a, name)) for name in names}

    def set_state(self, saved: dict) -> None:
        """Restore a ``get_state`` copy in place (same parameters n and zv_buffer); all or
        nothing: ConfigError naming the first array that does not fit, before any is written."""
        a = self._arrays
        names = STATE_ARRAYS + (("calib",) if "calib" in saved else ())
        for name in names:
            if name not in saved:
                raise ConfigError(f"core state: {name} is missing")
            src, dst = np.asarray(saved[name]), getattr(a, name)
            if src.dtype != dst.dtype or src.shape != dst.shape:
                raise ConfigError(f"core state: {name} has {src.dtype} {src.shape}, this core "
                                  f"needs {dst.dtype} {dst.shape}")
        for name in names:
            getattr(a, name)[...] = saved[name]

    def set_runtime_gyro_bias(self, bias) -> None:
        """A gyro bias (3,) rad/s measured while running, subtracted before the
        calibration's own (None or zeros: none)."""
        b = np.zeros(3) if bias is None else np.asarray(bias, float).reshape(3)
        cal = self._arrays.calib[0]
        cal["runtime_bias"] = b
        cal["runtime_bias_on"] = bool(b.any())

    # ---- running
    def process(self, block: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """block: float64 (N, N_IN), columns schema.IN_COLS (mag NaN = no reading).

        Returns (out (N, N_OUT) per schema.OUT_COLS, segs (M, N_SEG) per
        schema.SEG_COLS: the motion segments that ended inside this block).
        """
        block = np.asarray(block)
        if block.ndim != 2 or block.shape[1] != L.N_IN:
            raise ValueError(f"block must have shape (N, {L.N_IN}), got {block.shape}")
        return core_step(np.ascontiguousarray(block, dtype=np.float64), *self._arrays)

    def learned_gravity(self) -> float | None:
        """The |g| last learned at a rest (sec. 3.4.2), None if none was (what
        ``gravity_store`` writes to the calibration file)."""
        s = self._arrays.state[0]
        return float(s["gravity"]) if s["n_gravity_updates"] > 0 and self._params.offset_mode != "model" else None

    @property
    def counters(self) -> dict:
        s = self._arrays.state[0]
        return {name: int(s[field]) for name, field in R.COUNTERS.items()}

    def snapshot(self) -> dict:
        s = self._arrays.state[0]
        last = s["last_row"]
        return {
            "state": "motion" if s["moving"] else "rest",
            "initialized": bool(s["initialized"]),
            "gravity": float(s["gravity"]),
            "acc_noise_rest": s["sigma"].tolist(),
            "offsets_sensor": s["off_sensor"].tolist(),
            "offsets_earth": s["off_earth"].tolist(),
            "gyro_bias_rest": s["gyro_bias"].tolist(),
            "quat": last[L.OUT["qw"]:L.OUT["qw"] + 4].tolist(),
            "filter_quat": last[L.OUT["fqw"]:L.OUT["fqw"] + 4].tolist(),
            "pos": s["pos"].tolist(),
            "frame": self._params.frame,
            "segments": int(s["seg_no"]),
            "t": float(last[L.OUT["t"]]),
            "counters": self.counters,
        }


def _exact_copy(a: np.ndarray) -> np.ndarray:
    """A copy byte for byte: numpy's copy of a record leaves the padding between its fields
    undefined, and a saved state should be the same bytes each time it is taken."""
    return np.frombuffer(bytearray(a.tobytes()), a.dtype).reshape(a.shape)


def _gravity_ref(calibration) -> float | None:
    g = getattr(calibration, "gravity", None)
    if g is None:
        return None
    if isinstance(g, bool) or not isinstance(g, (int, float)) or not 1.0 <= g <= 20.0:
        raise ConfigError(f"calibration gravity must be a gravity magnitude in m/s^2, got {g!r}")
    return float(g)
