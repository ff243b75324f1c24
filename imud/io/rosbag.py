"""ROS bags in and out: ROS 1 ``.bag``, ROS 2 bag directories (sqlite3 or
MCAP storage) and single ``.mcap`` files, through the ``rosbags`` library.

In (:func:`read_bag`): one ``sensor_msgs/msg/Imu`` topic gives the samples,
one ``sensor_msgs/msg/MagneticField`` topic (if any) their magnetometer
column, and, for ``imud evaluate``, a ``geometry_msgs/msg/PoseStamped``
topic (default ``/truth/pose``) plus a ``std_msgs/msg/Bool`` topic (default
``/truth/movement``) the reference. Topics are picked by type; ``topics``
(the CLI's ``--topic``) names them where a bag has several of a type.

- Time: t = header stamp (device time), ns / 1e9; a bag whose IMU stamps are
  all zero (a driver that never set them) falls back to the bag's receive
  times, with a warning. ``host_ns`` holds the receive times.
- Units: ROS gives m/s², rad/s (imud's units) and tesla (imud: µT, so
  mag_uT = T * 1e6).
- Frames: REP-145 IMU data is in the sensor frame (``header.frame_id``),
  REP-103 world frames are ENU, as imud's; nothing is rotated. A ROS
  quaternion is (x, y, z, w) and rotates sensor into world, so imud's
  [w, x, y, z] is a reordering only.
- ``orientation_covariance[0] == -1`` marks "no orientation" (REP-145
  ``imu/data_raw``): such a message's orientation is not read. The
  orientation is never an input to the core (imud estimates its own); where
  a bag has one it is kept as the extra columns ``dev_qw..dev_qz`` (NaN
  where absent), as the Xsens driver keeps its device's quaternion.
  ``linear_acceleration_covariance[0]`` or ``angular_velocity_covariance[0]
  == -1`` mark a missing reading: the sample's acc or gyr is NaN (the core
  skips it and flags it).
- Magnetometer messages at another rate: each one goes to the IMU sample
  nearest in stamp, if that is within half an IMU period; when several
  land on one sample the nearest wins. Every other sample has no reading
  (NaN), which the core treats as a sample without magnetometer — a
  reading is used once, never held over later samples.
- The nominal rate is estimated from the stamps (integer ns): the number of
  regular steps (0.5..1.5 x the median) over their summed length.

Out (:func:`write_bag`): per device ``NS/imu/data`` (Imu: raw acc and gyr,
imud's orientation), ``NS/imu/mag`` (MagneticField, samples with a reading),
``NS/pose`` (PoseStamped, dead-reckoned position), ``NS/segment``
(std_msgs/String: the daemon's segment JSON) and ``/tf`` (world -> sensor
frame), plus the input's reference on ``/truth/pose`` and
``/truth/movement`` when it has one. Covariances: see :func:`rest_covariances`
and docs/ros.md.

``rosbags`` is the ``ros`` extra and imported only here, when a bag is read
or written.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imud.errors import InputError, UsageError
from imud.io.samples import Samples, check_rate
from imud.schema import IN_ACC, IN_GYR, IN_MAG, IN_T, N_IN, OUT, SEG_COLS
from imud.wire import encode_json

IMU = "sensor_msgs/msg/Imu"
MAG = "sensor_msgs/msg/MagneticField"
POSE = "geometry_msgs/msg/PoseStamped"
BOOL = "std_msgs/msg/Bool"
STRING = "std_msgs/msg/String"
TF = "tf2_msgs/msg/TFMessage"
ROLES = {IMU: "imu", MAG: "mag", POSE: "truth pose", BOOL: "truth movement"}
TRUTH_POSE_TOPIC = "/truth/pose"
TRUTH_MOVEMENT_TOPIC = "/truth/movement"
TRUTH_FRAME = "truth"     # the reference's own ENU world: origin and heading unrelated to imud's
UT_PER_TESLA = 1e6
DEVICE_Q_COLS = ["dev_qw", "dev_qx", "dev_qy", "dev_qz"]
BAG_SUFFIXES = (".bag", ".mcap", ".db3")
INSTALL_HINT = "pip install 'imud[ros]'"
_SUFFIX = {"rosbag1": ".bag", "mcap": ".mcap", "sqlite3": ".db3"}   # what rosbags opens by name

Q = ["qw", "qx", "qy", "qz"]
POS = ["pos_e", "pos_n", "pos_u"]


def _rosbags():
    try:
        import rosbags  # optional heavy dependency (the ros extra): only bag users need it
    except ModuleNotFoundError:
        raise UsageError(f"ROS bags need the rosbags library: {INSTALL_HINT}") from None
    return rosbags


def bag_name(path: str | Path) -> str:
    """A bag's device name: its file or directory name without the bag suffix."""
    name = Path(path).name
    for suffix in BAG_SUFFIXES:
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return name


# --------------------------------------------------------------------------- in


@contextmanager
def open_bag(path: str | Path, kind: str):
    """An open rosbags AnyReader for the bag at ``path`` of ``kind`` (readers.sniff).

    rosbags picks its format by file suffix; a file recognised by content
    under another name is opened through a correctly named link."""
    _rosbags()
    from rosbags.highlevel import AnyReader, AnyReaderError  # optional heavy dependency (ros extra)
    from rosbags.typesys import Stores, get_typestore  # optional heavy dependency (ros extra)

    path = Path(path)
    tmp = None
    if kind in _SUFFIX and path.suffix != _SUFFIX[kind]:
        tmp = tempfile.mkdtemp(prefix="imud-bag-")
        link = Path(tmp) / f"input{_SUFFIX[kind]}"
        os.symlink(path.resolve(), link)
        path_open = link
    else:
        path_open = path
    try:
        # bags from ROS 2 before Iron carry no message definitions: the current ones fill in
        reader = AnyReader([path_open], default_typestore=get_typestore(Stores.LATEST))
        try:
            reader.open()
        except Exception as exc:          # rosbags raises its own and sqlite3/yaml/OS errors
            raise InputError(f"{path}: cannot read as a ROS bag: {exc}") from None
        try:
            yield reader
        finally:
            reader.close()
    except AnyReaderError as exc:
        raise InputError(f"{path}: cannot read as a ROS bag: {exc}") from None
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)


def bag_topics(reader) -> dict[str, tuple[str, int]]:
    """topic -> (message type, message count) of an open reader."""
    out: dict[str, list] = {}
    for c in reader.connections:
        entry = out.setdefault(c.topic, [c.msgtype, 0])
        entry[1] += c.msgcount
    return {k: (v[0], v[1]) for k, v in sorted(out.items())}


def _listing(topics: dict, types=None) -> str:
    return ", ".join(f"{t} ({typ}, {n} msgs)" for t, (typ, n) in topics.items() if types is None or typ in types)


def choose_topics(path, topics: dict, wanted: list[str] | None) -> dict[str, str]:
    """Message type -> topic to read: the named ones, else one per type by the rules of
    docs/ros.md (the only one of its type; the reference only under its default name)."""
    chosen: dict[str, str] = {}
    for name in wanted or []:
        if name not in topics:
            raise InputError(f"{path}: no topic {name!r} (topics: {_listing(topics)})")
        typ = topics[name][0]
        if typ not in ROLES:
            raise InputError(f"{path}: topic {name!r} is {typ}; --topic takes "
                             f"{', '.join(ROLES)}")
        if typ in chosen:
            raise InputError(f"{path}: --topic names two {typ} topics ({chosen[typ]}, {name}): give one")
        chosen[typ] = name
    if IMU not in chosen:
        imus = [t for t, (typ, _) in topics.items() if typ == IMU]
        if not imus:
            raise InputError(f"{path}: no {IMU} topic (topics: {_listing(topics) or 'none'})")
        if len(imus) > 1:
            raise InputError(f"{path}: several {IMU} topics, name one with --topic: {_listing(topics, {IMU})}")
        chosen[IMU] = imus[0]
    if MAG not in chosen:
        mags = [t for t, (typ, _) in topics.items() if typ == MAG]
        ns = chosen[IMU].rsplit("/", 1)[0]
        same_ns = [t for t in mags if t.rsplit("/", 1)[0] == ns]
        if len(mags) == 1 or len(same_ns) == 1:
            chosen[MAG] = mags[0] if len(mags) == 1 else same_ns[0]
        elif mags:
            raise InputError(f"{path}: several {MAG} topics, name one with --topic: {_listing(topics, {MAG})}")
    for typ, default in ((POSE, TRUTH_POSE_TOPIC), (BOOL, TRUTH_MOVEMENT_TOPIC)):
        if typ not in chosen and topics.get(default, ("",))[0] == typ:
            chosen[typ] = default
    return chosen


def _stamp(h) -> int:
    return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)


def _imu_row(m):
    a, g, q = m.linear_acceleration, m.angular_velocity, m.orientation
    return (a.x, a.y, a.z, g.x, g.y, g.z, m.linear_acceleration_covariance[0],
            m.angular_velocity_covariance[0], m.orientation_covariance[0], q.w, q.x, q.y, q.z)


def _mag_row(m):
    f = m.magnetic_field
    return (f.x, f.y, f.z)


def _pose_row(m):
    p, q = m.pose.position, m.pose.orientation
    return (p.x, p.y, p.z, q.w, q.x, q.y, q.z)


_ROWS = {IMU: _imu_row, MAG: _mag_row, POSE: _pose_row, BOOL: lambda m: (float(m.data),)}


def _collect(reader, chosen: dict[str, str]):
    """type -> (header stamps ns, receive times ns, rows float64) of the chosen topics, bag order."""
    by_topic = {topic: typ for typ, topic in chosen.items()}
    conns = [c for c in reader.connections if c.topic in by_topic]
    got = {typ: ([], [], []) for typ in chosen}
    for conn, log_ns, raw in reader.messages(connections=conns):
        typ = by_topic[conn.topic]
        msg = reader.deserialize(raw, conn.msgtype)
        stamps, logs, rows = got[typ]
        stamps.append(_stamp(msg.header) if typ != BOOL else log_ns)
        logs.append(log_ns)
        rows.append(_ROWS[typ](msg))
    return {typ: (np.array(s, np.int64), np.array(lg, np.int64), np.array(r, np.float64).reshape(len(r), -1))
            for typ, (s, lg, r) in got.items()}


def estimate_rate_ns(stamps: np.ndarray, source: str) -> float:
    """Nominal rate (Hz) from integer-ns stamps: regular steps over their summed length,
    so ns rounding of the stamps costs ~1 ns over the whole recording, not per step."""
    dt = np.diff(np.asarray(stamps, np.int64))
    dt = dt[dt > 0]
    if dt.size == 0:
        raise InputError(f"{source}: no increasing header stamps, cannot tell the sample rate")
    med = np.median(dt)
    regular = dt[(dt > 0.5 * med) & (dt < 1.5 * med)]
    return check_rate(float(regular.size * 1e9 / regular.sum()), f"{source}: the stamps' rate")


def match_nearest(target_ns: np.ndarray, source_ns: np.ndarray, max_ns: float) -> tuple[np.ndarray, np.ndarray]:
    """Pair each source stamp with the target stamp nearest to it, within ``max_ns``;
    a target gets at most one source (the nearest; the earlier on a tie).
    Returns (target index, source index) of the pairs."""
    target_ns = np.asarray(target_ns, np.int64)
    source_ns = np.asarray(source_ns, np.int64)
    if not len(target_ns) or not len(source_ns):
        return np.empty(0, np.int64), np.empty(0, np.int64)
    order = np.argsort(target_ns, kind="stable")
    st = target_ns[order]
    j = np.clip(np.searchsorted(st, source_ns), 1, len(st) - 1) if len(st) > 1 else np.zeros(len(source_ns), np.int64)
    lo = j - 1 if len(st) > 1 else j
    d_lo = np.abs(source_ns - st[lo])
    d_hi = np.abs(st[j] - source_ns)
    k = np.where(d_hi < d_lo, j, lo)
    d = np.minimum(d_lo, d_hi)
    ok = np.flatnonzero(d <= max_ns)
    # one source per target: sort by (target, distance) and keep each target's first
    sel = ok[np.lexsort((d[ok], k[ok]))]
    first = np.ones(len(sel), bool)
    first[1:] = k[sel][1:] != k[sel][:-1]
    sel = sel[first]
    return order[k[sel]], sel


def _reference(path, imu_ns, imu_log, pose, movement):
    """BROAD-style truth (readers.Samples.truth) on the IMU samples' stamps.

    Pose: copied where a pose has the sample's stamp, else interpolated
    between the poses around it (position linearly, quaternion normalised
    linear on the nearer hemisphere) when they are at most 3 pose periods
    apart; NaN outside. Movement: the last Bool received at or before the
    sample (by receive time), False before the first; without the topic
    every sample with a finite pose counts."""
    p_ns, _, rows = pose
    order = np.argsort(p_ns, kind="stable")
    p_ns, rows = p_ns[order], rows[order]
    n = len(imu_ns)
    pos = np.full((n, 3), np.nan)
    quat = np.full((n, 4), np.nan)
    if len(p_ns):
        j = np.searchsorted(p_ns, imu_ns)
        exact = (j < len(p_ns)) & (p_ns[np.minimum(j, len(p_ns) - 1)] == imu_ns)
        pos[exact], quat[exact] = rows[j[exact], :3], rows[j[exact], 3:]
        gap = 3.0 * np.median(np.diff(p_ns)) if len(p_ns) > 1 else 0.0
        inner = ~exact & (j > 0) & (j < len(p_ns))
        a, b = j[inner] - 1, j[inner]
        span = (p_ns[b] - p_ns[a]).astype(np.float64)
        near = span <= gap
        idx, a, b, span = np.flatnonzero(inner)[near], a[near], b[near], span[near]
        w = ((imu_ns[idx] - p_ns[a]) / span)[:, None]
        pos[idx] = rows[a, :3] * (1 - w) + rows[b, :3] * w
        qa, qb = rows[a, 3:], rows[b, 3:]
        qb = np.where((np.sum(qa * qb, axis=1) < 0)[:, None], -qb, qb)
        qi = qa * (1 - w) + qb * w
        quat[idx] = qi / np.linalg.norm(qi, axis=1, keepdims=True)
    if movement is not None:
        m_log, m_rows = movement[1], movement[2][:, 0]
        order = np.argsort(m_log, kind="stable")
        k = np.searchsorted(m_log[order], imu_log, side="right") - 1
        moving = np.where(k >= 0, m_rows[order][np.maximum(k, 0)] > 0.5, False)
    else:
        moving = np.isfinite(quat).all(axis=1) & np.isfinite(pos).all(axis=1)
    if not np.isfinite(quat).any():
        raise InputError(f"{path}: the reference pose topic has no pose at the IMU samples' stamps")
    return {"opt_quat": quat, "opt_pos": pos, "movement": moving}


def read_bag(path: str | Path, kind: str, topics: list[str] | None = None) -> Samples:
    """The IMU samples (and magnetometer, reference) of a ROS bag (module docstring)."""
    path = Path(path)
    with open_bag(path, kind) as reader:
        available = bag_topics(reader)
        chosen = choose_topics(path, available, topics)
        got = _collect(reader, chosen)
    imu_ns, imu_log, rows = got[IMU]
    n = len(imu_ns)
    if n < 2:
        raise InputError(f"{path}: topic {chosen[IMU]} has {n} message(s), needs at least 2")
    if not imu_ns.any():
        warnings.warn(f"{path}: {chosen[IMU]}: every header stamp is zero: using the bag's receive times")
        imu_ns = imu_log.copy()
        for typ in (MAG, POSE):
            if typ in got:
                got[typ] = (got[typ][1], got[typ][1], got[typ][2])
    data = np.full((n, N_IN), np.nan)
    data[:, IN_T] = imu_ns / 1e9
    data[:, IN_ACC] = np.where((rows[:, 6] == -1)[:, None], np.nan, rows[:, 0:3])
    data[:, IN_GYR] = np.where((rows[:, 7] == -1)[:, None], np.nan, rows[:, 3:6])
    for what, col in (("linear acceleration", 6), ("angular velocity", 7)):
        if (rows[:, col] == -1).all():
            raise InputError(f"{path}: {chosen[IMU]}: every message marks its {what} as missing "
                             f"(covariance[0] = -1): imud needs acc and gyr")
    rate_hz = estimate_rate_ns(imu_ns, f"{path}: {chosen[IMU]}")
    if MAG in got:
        mag_ns, _, mag = got[MAG]
        ti, si = match_nearest(imu_ns, mag_ns, 0.5e9 / rate_hz)
        data[ti, IN_MAG] = mag[si] * UT_PER_TESLA
        if len(si) < len(mag_ns):
            warnings.warn(f"{path}: {chosen[MAG]}: {len(mag_ns) - len(si)} of {len(mag_ns)} magnetometer "
                          f"messages have no IMU sample of their own within half a period: not used")
    has_q = (rows[:, 8] != -1) & (np.linalg.norm(rows[:, 9:13], axis=1) > 0.5)
    extra = None
    if has_q.any():
        extra = np.where(has_q[:, None], rows[:, 9:13], np.nan)
    truth = None
    if POSE in got:
        truth = _reference(path, imu_ns, imu_log, got[POSE], got.get(BOOL))
    return Samples(data=data, rate_hz=rate_hz, name=bag_name(path), host_ns=imu_log, extra=extra, truth=truth)


# --------------------------------------------------------------------------- out


def rest_covariances(samples: Samples, state: np.ndarray, min_samples: int = 20) -> dict[str, np.ndarray]:
    """Per-axis noise variances of acc, gyr and mag measured at rest (diagonal 3x3, row-major).

    Pooled within-rest variance: each run of rest samples (the core's
    ``state`` 0) contributes its squared deviations from its own mean, so a
    pose change or bias drift between rests does not count as noise. Rest
    runs shorter than ``min_samples`` are skipped; with fewer than
    ``min_samples`` samples in all, or no reading, a covariance is all zero
    (ROS: "unknown")."""
    rest = np.asarray(state) == 0
    edges = np.flatnonzero(np.diff(np.concatenate(([0], rest.astype(np.int8), [0]))))
    runs = [(a, b) for a, b in zip(edges[::2], edges[1::2]) if b - a >= min_samples]
    out = {}
    for key, cols in (("acc", IN_ACC), ("gyr", IN_GYR), ("mag", IN_MAG)):
        sq = np.zeros(3)
        dof = 0
        scale = 1 / UT_PER_TESLA if key == "mag" else 1.0
        for a, b in runs:
            block = samples.data[a:b, cols] * scale
            block = block[np.isfinite(block).all(axis=1)]
            if len(block) >= 2:
                sq += ((block - block.mean(axis=0)) ** 2).sum(axis=0)
                dof += len(block) - 1
        cov = np.zeros(9)
        if dof >= min_samples:
            cov[[0, 4, 8]] = sq / dof
        out[key] = cov
    return out


@dataclass
class Stream:
    """One device's replay, as :func:`write_bag` writes it."""

    namespace: str            # "/imud" or "/imud/<device>"
    frame_id: str             # sensor frame (REP-145 header.frame_id)
    samples: Samples
    out: np.ndarray           # core output, columns schema.OUT_COLS
    segs: np.ndarray          # segment table, columns schema.SEG_COLS


def out_kind(path: str | Path) -> str:
    """"mcap", "rosbag1" or "sqlite3" (a ROS 2 bag directory) by the output name."""
    suffix = Path(path).suffix.lower()
    return {".mcap": "mcap", ".bag": "rosbag1"}.get(suffix, "sqlite3")


KIND_LABEL = {"mcap": "MCAP file, ROS 2 messages", "rosbag1": "ROS 1 bag",
              "sqlite3": "ROS 2 bag directory, sqlite3 storage"}

TF_MSG_ROS1 = "geometry_msgs/TransformStamped[] transforms"


class _Messages:
    """Build messages of one ROS version from plain values (rosbags' typestore classes)."""

    def __init__(self, ros1: bool):
        from rosbags.typesys import Stores, get_typestore, get_types_from_msg  # optional heavy dependency

        self.ros1 = ros1
        self.store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        if ros1 and TF not in self.store.fielddefs:     # tf2_msgs is not in rosbags' noetic store
            self.store.register(get_types_from_msg(TF_MSG_ROS1, TF))
        self.T = self.store.types
        self.serialize = self.store.serialize_ros1 if ros1 else self.store.serialize_cdr
        self.seq = 0

    def header(self, ns: int, frame: str):
        stamp = self.T["builtin_interfaces/msg/Time"](ns // 1_000_000_000, ns % 1_000_000_000)
        if self.ros1:
            self.seq += 1
            return self.T["std_msgs/msg/Header"](self.seq, stamp, frame)
        return self.T["std_msgs/msg/Header"](stamp, frame)

    def vec(self, x):
        return self.T["geometry_msgs/msg/Vector3"](float(x[0]), float(x[1]), float(x[2]))

    def quat(self, q):   # imud [w, x, y, z] -> ROS (x, y, z, w)
        return self.T["geometry_msgs/msg/Quaternion"](float(q[1]), float(q[2]), float(q[3]), float(q[0]))


def _stamps_ns(t: np.ndarray) -> np.ndarray:
    """Sample times (s) as integer ns stamps; -1 where a stamp cannot hold them (NaN, negative,
    past ROS 2's int32 seconds)."""
    t = np.asarray(t, np.float64)
    ok = np.isfinite(t) & (t >= 0) & (t < 2 ** 31)
    return np.where(ok, np.round(np.where(ok, t, 0) * 1e9), -1).astype(np.int64)


def write_bag(path: str | Path, streams: list[Stream], world_frame: str = "odom",
              progress=None) -> dict[str, tuple[str, int]]:
    """Write ``streams`` as a bag of the kind :func:`out_kind` names; returns topic ->
    (message type, messages written). ``path`` must not exist; ``progress(done)``
    after each stream."""
    _rosbags()
    from rosbags.rosbag1 import Writer as Writer1  # optional heavy dependency (ros extra)
    from rosbags.rosbag2 import StoragePlugin, Writer as Writer2  # optional heavy dependency (ros extra)

    path = Path(path)
    kind = out_kind(path)
    if path.exists() or path.is_symlink():
        raise UsageError(f"{path}: exists (give --force to replace it)")
    path.parent.mkdir(parents=True, exist_ok=True)
    ros1 = kind == "rosbag1"
    mk = _Messages(ros1)
    # a single .mcap is the one storage file of a ROS 2 bag directory written beside it
    target = path.with_name(f".{path.name}.tmp") if kind == "mcap" else path
    if kind == "mcap":
        shutil.rmtree(target, ignore_errors=True)
    if ros1:
        writer = Writer1(target)
    else:
        writer = Writer2(target, version=8,
                         storage_plugin=StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3)
    counts: dict[str, list] = {}
    conns: dict[str, object] = {}

    def put(topic: str, typ: str, ns: int, msg) -> None:
        if topic not in conns:
            conns[topic] = writer.add_connection(topic, typ, typestore=mk.store)
            counts[topic] = [typ, 0]
        writer.write(conns[topic], ns, mk.serialize(msg, typ))
        counts[topic][1] += 1

    try:
        writer.open()
        done = 0
        for s in streams:
            _write_stream(put, mk, s, world_frame)
            done += len(s.samples)
            if progress is not None:
                progress(done)
        writer.close()
    except BaseException:
        if target.is_dir():
            shutil.rmtree(target, ignore_errors=True)
        else:
            target.unlink(missing_ok=True)
        raise
    if kind == "mcap":
        inner = target / f"{target.name}.mcap"
        os.replace(inner, path)
        shutil.rmtree(target, ignore_errors=True)
    return {k: (v[0], v[1]) for k, v in counts.items()}


def _write_stream(put, mk: _Messages, s: Stream, world: str) -> None:
    T = mk.T
    data, out = s.samples.data, s.out
    ns = _stamps_ns(data[:, IN_T])
    if (ns < 0).any():
        warnings.warn(f"{s.samples.name}: {int((ns < 0).sum())} sample(s) with a time no ROS stamp can "
                      f"hold (NaN, negative): not written")
    cov = rest_covariances(s.samples, out[:, OUT["state"]])
    q = out[:, [OUT[c] for c in Q]]
    pos = out[:, [OUT[c] for c in POS]]
    no_q = np.full(9, 0.0)
    no_q[0] = -1.0
    unknown = np.zeros(9)
    nsp = s.namespace.rstrip("/")
    mag_ok = np.isfinite(data[:, IN_MAG]).all(axis=1)
    mag_t = data[:, IN_MAG] / UT_PER_TESLA
    truth = s.samples.truth
    last_moving = None
    for i in np.flatnonzero(ns >= 0):
        stamp = int(ns[i])
        q_ok = bool(np.isfinite(q[i]).all())
        ori = mk.quat(q[i]) if q_ok else mk.quat((1.0, 0.0, 0.0, 0.0))
        put(f"{nsp}/imu/data", IMU, stamp, T[IMU](
            mk.header(stamp, s.frame_id), ori, unknown if q_ok else no_q,
            mk.vec(data[i, IN_GYR]), cov["gyr"], mk.vec(data[i, IN_ACC]), cov["acc"]))
        if mag_ok[i]:
            put(f"{nsp}/imu/mag", MAG, stamp, T[MAG](mk.header(stamp, s.frame_id), mk.vec(mag_t[i]), cov["mag"]))
        if q_ok and np.isfinite(pos[i]).all():
            pose = T["geometry_msgs/msg/Pose"](T["geometry_msgs/msg/Point"](*map(float, pos[i])), ori)
            put(f"{nsp}/pose", POSE, stamp, T[POSE](mk.header(stamp, world), pose))
            tf = T["geometry_msgs/msg/TransformStamped"](
                mk.header(stamp, world), s.frame_id,
                T["geometry_msgs/msg/Transform"](mk.vec(pos[i]), ori))
            put("/tf", TF, stamp, T[TF]([tf]))
        if truth is not None:
            # every sample, NaN where the reference lost the sensor: a reader must not bridge the gap
            tq, tp = truth["opt_quat"][i], truth["opt_pos"][i]
            pose = T["geometry_msgs/msg/Pose"](T["geometry_msgs/msg/Point"](*map(float, tp)), mk.quat(tq))
            put(TRUTH_POSE_TOPIC, POSE, stamp, T[POSE](mk.header(stamp, TRUTH_FRAME), pose))
            moving = bool(truth["movement"][i])
            if moving != last_moving:      # on change: readers hold the last value
                put(TRUTH_MOVEMENT_TOPIC, BOOL, stamp, T[BOOL](moving))
                last_moving = moving
    for row in np.asarray(s.segs).reshape(-1, len(SEG_COLS)):
        seg = {"device": s.samples.name, **dict(zip(SEG_COLS, row.tolist()))}
        stamp = int(_stamps_ns(np.array([seg["t_end"]]))[0])
        if stamp >= 0:
            put(f"{nsp}/segment", STRING, stamp, T[STRING](encode_json(seg).decode()))

