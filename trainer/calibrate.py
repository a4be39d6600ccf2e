"""The camera's blur model (eq. 13) and its range/bearing noise, fitted to a log of its frames.

A log is two CSV files with a header row:

- frames: `t, speed, in_view, detected`, one row per camera frame: the time (s, increasing), the
  camera footprint's speed (m/s), the landmarks the map puts in the footprint at the true pose,
  and how many of them the detector reported;
- detections (optional): `t, range, bearing, true_range, true_bearing`, one row per detected
  landmark, measured and true (m, rad, robot frame).

or a ROS 2 bag (a rosbag2 folder, sqlite3 or MCAP storage, read with the `rosbags` package, no ROS
install) of `blurnav_msgs/msg/CameraFrame` messages (protocol/ros/CameraFrame.msg), one per frame,
holding the same fields (`read_bag`, `write_bag`).

`fit_blur` fits p(z|v) = s1 (1 - 1/(1 + exp(-s2 v + s3))) + s4 by maximum likelihood, each frame's
detections a binomial draw from its landmarks in view, with 95 % Wald intervals from the Fisher
information; `fit_noise` the range and bearing standard deviations (zero-mean errors) with
chi-square intervals. A log that cannot identify the model is refused before any fit, with one
line that says what it lacks (`check_log`). `simulate_log` drives the simulator at a range of
speeds and writes the log its camera would, so a calibration can be tried, and tested, against
known parameters.
"""

import csv
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from blurnav.sim.params import BlurParams

__all__ = [
    "DETECTION_COLUMNS",
    "FRAME_COLUMNS",
    "Calibration",
    "Estimate",
    "Log",
    "calibrate",
    "check_log",
    "fit_blur",
    "fit_noise",
    "read_bag",
    "read_log",
    "robot_toml",
    "simulate_log",
    "write_bag",
    "write_log",
]

FRAME_COLUMNS = ("t", "speed", "in_view", "detected")
DETECTION_COLUMNS = ("t", "range", "bearing", "true_range", "true_bearing")
BLUR_KEYS = ("s1", "s2", "s3", "s4")

MIN_FRAMES = 200
"""Frames with a landmark in view a calibration needs."""
MIN_DETECTIONS = 30
"""Detections with ground truth the noise estimate needs."""
SPEED_BIN = 0.05
"""m/s: the width of the speed bins `check_log` reads the detection rate in."""
BIN_LANDMARKS = 20
"""Landmarks in view a speed bin needs before its rate counts."""
HIGH, LOW = 0.8, 0.2
"""The log must hold speeds detecting at least HIGH of the landmarks in view and speeds detecting
at most LOW: the two plateaus of eq. 13 and the fall between them."""
Z95 = 1.959963984540054

MSGTYPE = "blurnav_msgs/msg/CameraFrame"
MSG_PATH = Path(__file__).resolve().parents[1] / "protocol" / "ros" / "CameraFrame.msg"
"""The ROS 2 message a bag log holds, one per frame."""
TOPIC = "/blurnav/camera"


@dataclass(frozen=True)
class Log:
    t: np.ndarray
    speed: np.ndarray
    in_view: np.ndarray
    detected: np.ndarray
    detections: np.ndarray | None = None
    """(m, 5): t, range, bearing, true range, true bearing; None without ground truth."""
    source: str = "log"


@dataclass(frozen=True)
class Estimate:
    value: float
    low: float
    high: float
    """The 95 % interval."""

    def covers(self, x: float) -> bool:
        return self.low <= x <= self.high

    def as_dict(self) -> dict:
        return {"value": self.value, "ci95": [self.low, self.high]}


@dataclass(frozen=True)
class Calibration:
    blur: dict[str, Estimate]
    v50: Estimate
    """The speed at which half of the landmarks in view are detected, m/s."""
    range_std: Estimate | None
    bearing_std: Estimate | None
    frames: int
    in_view: int
    detected: int
    speeds: tuple[float, float]
    source: str

    def blur_params(self) -> BlurParams:
        return BlurParams(**{k: e.value for k, e in self.blur.items()})

    def as_dict(self) -> dict:
        noise = {
            k: (e.as_dict() if e is not None else None)
            for k, e in (("range_std", self.range_std), ("bearing_std", self.bearing_std))
        }
        return {
            "source": self.source,
            "frames": self.frames,
            "in_view": self.in_view,
            "detected": self.detected,
            "speeds": list(self.speeds),
            "blur": {k: e.as_dict() for k, e in self.blur.items()},
            "v50": self.v50.as_dict(),
            **noise,
        }


# --- reading ---------------------------------------------------------------------------------
def _read_csv(path: Path, columns: tuple[str, ...]) -> np.ndarray:
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read the log: {e}") from None
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        raise ValueError(f"{path}: empty; the first row names the columns {', '.join(columns)}")
    header = [c.strip() for c in rows[0]]
    missing = [c for c in columns if c not in header]
    if missing:
        raise ValueError(
            f"{path}: no column {missing[0]!r}; the first row names the columns "
            f"{', '.join(columns)} (got {', '.join(header)})"
        )
    idx = [header.index(c) for c in columns]
    out = np.empty((len(rows) - 1, len(columns)))
    for i, row in enumerate(rows[1:]):
        line = i + 2
        if len(row) != len(header):
            raise ValueError(f"{path} line {line}: {len(row)} fields, the header has {len(header)}")
        for j, k in enumerate(idx):
            try:
                x = float(row[k])
            except ValueError:
                msg = f"{path} line {line}: {columns[j]} {row[k]!r} is not a number"
                raise ValueError(msg) from None
            if not math.isfinite(x):
                raise ValueError(f"{path} line {line}: {columns[j]} is {row[k]}, not finite")
            out[i, j] = x
    return out


def _validated(a: np.ndarray, dets: np.ndarray | None, source: str, where) -> Log:
    """A Log from frame rows (t, speed, in_view, detected) and detection rows; `where(i)` names
    frame i in an error ("f.csv line 3", "bag frame 2")."""
    bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
    if bad.size:
        raise ValueError(f"{where(bad[0])}: a value is not finite")
    t, speed, in_view, detected = a.T
    for name, col in (("in_view", in_view), ("detected", detected)):
        bad = np.flatnonzero((col < 0) | (col != np.round(col)))
        if bad.size:
            raise ValueError(f"{where(bad[0])}: {name} {col[bad[0]]:g} is not a count (>= 0)")
    bad = np.flatnonzero(speed < 0)
    if bad.size:
        raise ValueError(f"{where(bad[0])}: speed {speed[bad[0]]:g} m/s is negative")
    bad = np.flatnonzero(detected > in_view)
    if bad.size:
        i = bad[0]
        raise ValueError(
            f"{where(i)}: detected {detected[i]:g} > in_view {in_view[i]:g} (a detection the "
            "map does not place in the footprint: wrong association or footprint)"
        )
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        raise ValueError(f"{where(bad[0] + 1)}: t {t[bad[0] + 1]:g} does not increase")
    if dets is not None:
        if not np.isfinite(dets).all():
            raise ValueError(f"{source}: a detection's value is not finite")
        if ((dets[:, 1] < 0) | (dets[:, 3] < 0)).any():
            raise ValueError(f"{source}: a detection's range is negative")
    return Log(t, speed, in_view.astype(np.int64), detected.astype(np.int64), dets, source)


def read_log(frames: str | Path, detections: str | Path | None = None, topic: str = TOPIC) -> Log:
    """Read and validate a log: frames (and detections) CSV files, or a ROS 2 bag's folder
    (read_bag); one ValueError line for anything wrong."""
    frames = Path(frames)
    if frames.is_dir():
        if detections is not None:
            raise ValueError(f"{frames} is a ROS 2 bag: its frames hold the detections")
        return read_bag(frames, topic)
    a = _read_csv(frames, FRAME_COLUMNS)
    dets = None
    if detections is not None:
        dets = _read_csv(Path(detections), DETECTION_COLUMNS)
        bad = np.flatnonzero((dets[:, 1] < 0) | (dets[:, 3] < 0))
        if bad.size:
            raise ValueError(f"{detections} line {bad[0] + 2}: a range is negative")
    return _validated(a, dets, str(frames), lambda i: f"{frames} line {i + 2}")


def write_log(log: Log, frames: str | Path, detections: str | Path | None = None) -> None:
    """Write `log` in the module's format (atomically, as every output)."""
    from blurnav.runtime_py.fileio import write_text_atomic

    lines = [",".join(FRAME_COLUMNS)]
    for t, v, n, m in zip(log.t, log.speed, log.in_view, log.detected, strict=True):
        lines.append(f"{t:.3f},{v:.6f},{n:d},{m:d}")
    write_text_atomic(frames, "\n".join(lines) + "\n")
    if detections is not None:
        if log.detections is None:
            raise ValueError("this log has no detections with ground truth to write")
        lines = [",".join(DETECTION_COLUMNS)]
        for t, *row in log.detections:
            lines.append(f"{t:.3f}," + ",".join(f"{x:.6f}" for x in row))
        write_text_atomic(detections, "\n".join(lines) + "\n")


# --- ROS 2 bags -----------------------------------------------------------------------------


def _typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(MSG_PATH.read_text(), MSGTYPE))
    return store


def read_bag(path: str | Path, topic: str = TOPIC) -> Log:
    """A log from the CameraFrame messages on `topic` of a ROS 2 bag (its folder), validated as a
    CSV log is; one ValueError line for a bag that is not one, or holds no such topic."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError

    path = Path(path)
    frames, dets = [], []
    try:
        with AnyReader([path], default_typestore=_typestore()) as reader:
            conns = [c for c in reader.connections if c.topic == topic]
            if not conns or any(c.msgtype != MSGTYPE for c in conns):
                have = ", ".join(f"{c.topic} ({c.msgtype})" for c in reader.connections)
                raise ValueError(
                    f"{path}: no {MSGTYPE} messages on {topic} (the bag has {have or 'none'})"
                )
            for conn, _, raw in reader.messages(connections=conns):
                m = reader.deserialize(raw, conn.msgtype)
                t = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                k = len(m.range)
                if len(m.bearing) != k or len(m.true_range) != len(m.true_bearing):
                    raise ValueError(f"{path}: a frame at t={t:.3f} has ragged arrays")
                if len(m.true_range) not in (0, k):
                    raise ValueError(
                        f"{path}: a frame at t={t:.3f} has {len(m.true_range)} true ranges "
                        f"for {k} detections"
                    )
                frames.append((t, m.speed, m.in_view, k))
                if len(m.true_range):
                    at = np.full(k, t)
                    dets.append(np.stack([at, m.range, m.bearing, m.true_range, m.true_bearing], 1))
    except (AnyReaderError, ReaderError, KeyError, AssertionError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ValueError(f"{path}: not a readable ROS 2 bag: {first}") from None
    if not frames:
        raise ValueError(f"{path}: no messages on {topic}")
    a = np.array(frames, dtype=float)
    dets = np.concatenate(dets) if dets else None
    return _validated(a, dets, str(path), lambda i: f"{path} frame {i + 1} (t={a[i, 0]:.3f} s)")


def write_bag(log: Log, path: str | Path, topic: str = TOPIC, storage: str = "sqlite3") -> None:
    """`log` as a ROS 2 bag of CameraFrame messages (`storage`: sqlite3 or mcap) in the new
    folder `path`: written beside it and moved there complete, so an interrupted write leaves
    no bag."""
    import shutil
    import tempfile

    path = Path(path)
    if path.exists():
        raise ValueError(f"{path}: exists; a bag is written to a new folder")
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.name}.") as tmp:
        _write_bag(log, Path(tmp) / path.name, topic, storage)
        shutil.move(Path(tmp) / path.name, path)


def _write_bag(log: Log, path: Path, topic: str, storage: str) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = _typestore()
    Frame = store.types[MSGTYPE]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    dets = log.detections if log.detections is not None else np.empty((0, 5))
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conn = w.add_connection(topic, MSGTYPE, typestore=store)
        lo = np.searchsorted(dets[:, 0], log.t - 5e-4)  # the detections are in time order
        hi = np.searchsorted(dets[:, 0], log.t + 5e-4)
        for i, (t, v, n, m) in enumerate(
            zip(log.t, log.speed, log.in_view, log.detected, strict=True)
        ):
            ns = round(t * 1e9)
            rows = dets[lo[i] : hi[i]]
            if log.detections is None:
                meas = np.zeros((int(m), 2))
                rows = np.empty((0, 5))
            else:
                meas = rows[:, 1:3]
            msg = Frame(
                header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="camera"),
                speed=float(v),
                in_view=int(n),
                range=np.ascontiguousarray(meas[:, 0], dtype=np.float64),
                bearing=np.ascontiguousarray(meas[:, 1], dtype=np.float64),
                true_range=np.ascontiguousarray(rows[:, 3], dtype=np.float64),
                true_bearing=np.ascontiguousarray(rows[:, 4], dtype=np.float64),
            )
            w.write(conn, ns, store.serialize_cdr(msg, MSGTYPE))


# --- what a log must hold --------------------------------------------------------------------
def check_log(log: Log) -> None:
    """Refuse a log that cannot identify eq. 13: too few frames with a landmark in view, or
    speeds that do not reach both plateaus (one ValueError line saying what is missing)."""
    seen = log.in_view > 0
    if int(seen.sum()) < MIN_FRAMES:
        raise ValueError(
            f"{log.source}: too short: {int(seen.sum())} frames with a landmark in view; a "
            f"calibration needs at least {MIN_FRAMES} (drive longer over the landmarks)"
        )
    v, n, m = log.speed[seen], log.in_view[seen], log.detected[seen]
    bins = np.floor(v / SPEED_BIN).astype(np.int64)
    nb = np.bincount(bins, weights=n)
    mb = np.bincount(bins, weights=m)
    ok = nb >= BIN_LANDMARKS
    rate = np.where(ok, mb / np.maximum(nb, 1), np.nan)
    span = f"{v.min():.2f}-{v.max():.2f} m/s"
    if not ok.any():
        raise ValueError(f"{log.source}: too short: no speed bin holds {BIN_LANDMARKS} landmarks")
    top, bottom = np.nanmax(rate), np.nanmin(rate)
    if top < HIGH:
        raise ValueError(
            f"{log.source}: too narrow in speed: at most {top:.0%} of the landmarks in view are "
            f"detected over {span}; drive slower too, until at least {HIGH:.0%} are"
        )
    if bottom > LOW:
        raise ValueError(
            f"{log.source}: too narrow in speed: at least {bottom:.0%} of the landmarks in view "
            f"are detected over {span}; drive faster too, until at most {LOW:.0%} are"
        )


# --- the fits --------------------------------------------------------------------------------
def _p_and_grad(theta: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 13 unclamped at the speeds v, and its gradient in (s1, s2, s3, s4): (k,), (k, 4)."""
    s1, s2, s3, _ = theta
    x = s3 - s2 * v
    sig = 0.5 * (1.0 + np.tanh(0.5 * x))  # the logistic of x, without overflow
    ds = sig * (1.0 - sig)
    p = s1 * sig + theta[3]
    grad = np.stack([sig, -s1 * ds * v, s1 * ds, np.ones_like(v)], axis=1)
    return p, grad


_EPS = 1e-9


def _nll(theta, v, n, m) -> tuple[float, np.ndarray]:
    p, g = _p_and_grad(theta, v)
    q = np.clip(p, _EPS, 1.0 - _EPS)
    inside = (p > _EPS) & (p < 1.0 - _EPS)  # the clamp's gradient is 0 outside
    nll = -np.sum(m * np.log(q) + (n - m) * np.log1p(-q))
    dq = np.where(inside, -(m / q - (n - m) / (1.0 - q)), 0.0)
    return float(nll), dq @ g


def fit_blur(log: Log) -> tuple[dict[str, Estimate], Estimate]:
    """Maximum-likelihood eq. 13 with 95 % Wald intervals (the expected Fisher information), and
    v50, the speed detecting half of the landmarks in view (delta method)."""
    from scipy.optimize import minimize

    check_log(log)
    seen = log.in_view > 0
    v, n, m = log.speed[seen], log.in_view[seen].astype(float), log.detected[seen].astype(float)
    # start: the plateaus from the slowest and fastest fifths, the fall where the rate halves
    order = np.argsort(v, kind="stable")
    fifth = max(1, len(v) // 5)
    lo_rate = m[order[:fifth]].sum() / n[order[:fifth]].sum()
    hi_rate = m[order[-fifth:]].sum() / n[order[-fifth:]].sum()
    cum_n, cum_m = np.cumsum(n[order]), np.cumsum(m[order])
    rate_at = (cum_m[-1] - cum_m) / np.maximum(cum_n[-1] - cum_n, 1)
    half = np.searchsorted(-rate_at, -0.5 * (lo_rate + hi_rate))
    v_half = float(v[order[min(half, len(v) - 1)]])
    s2 = 4.0 / max(v.max() - v.min(), 1e-3) * 2.0
    theta0 = np.array([max(lo_rate - hi_rate, 0.05), s2, s2 * v_half, min(max(hi_rate, 0.0), 0.5)])
    bounds = [(1e-3, 2.0), (1e-3, 1000.0), (-1000.0, 1000.0), (0.0, 1.0)]
    best = None
    for scale in (1.0, 0.5, 2.0):  # a few starts on the fall's steepness: the fit is not convex
        t0 = theta0 * np.array([1.0, scale, scale, 1.0])
        r = minimize(_nll, t0, args=(v, n, m), jac=True, method="L-BFGS-B", bounds=bounds)
        if best is None or r.fun < best.fun:
            best = r
    theta = best.x
    p, g = _p_and_grad(theta, v)
    q = np.clip(p, 1e-6, 1.0 - 1e-6)
    inside = (p > 0.0) & (p < 1.0)
    w = np.where(inside, n / (q * (1.0 - q)), 0.0)
    info = (g * w[:, None]).T @ g
    if not np.all(np.isfinite(info)) or np.linalg.cond(info) > 1e14:
        raise ValueError(
            f"{log.source}: the log does not identify eq. 13 (its Fisher information is "
            "singular): drive at more speeds across the fall of the detection rate"
        )
    cov = np.linalg.inv(info)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    lows = [b[0] for b in bounds]
    highs = [b[1] for b in bounds]
    theta = [float(x) for x in theta]
    est = {
        k: Estimate(
            float(theta[i]),
            float(max(theta[i] - Z95 * se[i], lows[i])),
            float(min(theta[i] + Z95 * se[i], highs[i])),
        )
        for i, k in enumerate(BLUR_KEYS)
    }
    # v50: s1 sig(s3 - s2 v) + s4 = 1/2  ->  v = (s3 - logit((1/2 - s4) / s1)) / s2
    s1, s2, s3, s4 = theta
    y = (0.5 - s4) / s1
    if not 0.0 < y < 1.0:
        raise ValueError(f"{log.source}: the fitted model never detects half the landmarks")
    lg = math.log(y / (1.0 - y))
    v50 = (s3 - lg) / s2
    dlg_dy = 1.0 / (y * (1.0 - y))
    grad = np.array([dlg_dy * y / s1 / s2, -v50 / s2, 1.0 / s2, dlg_dy / s1 / s2])
    se50 = math.sqrt(max(float(grad @ cov @ grad), 0.0))
    return est, Estimate(v50, v50 - Z95 * se50, v50 + Z95 * se50)


def fit_noise(log: Log) -> tuple[Estimate | None, Estimate | None]:
    """The range (m) and bearing (rad) standard deviations of zero-mean errors, with chi-square
    95 % intervals; (None, None) without ground truth."""
    from scipy.stats import chi2

    if log.detections is None:
        return None, None
    d = log.detections
    if len(d) < MIN_DETECTIONS:
        raise ValueError(
            f"{log.source}: {len(d)} detections with ground truth; the noise estimate needs at "
            f"least {MIN_DETECTIONS}"
        )
    out = []
    for err in (d[:, 1] - d[:, 3], np.angle(np.exp(1j * (d[:, 2] - d[:, 4])))):
        k = len(err)
        ss = float(np.sum(err**2))
        sd = math.sqrt(ss / k)
        out.append(
            Estimate(sd, math.sqrt(ss / chi2.ppf(0.975, k)), math.sqrt(ss / chi2.ppf(0.025, k)))
        )
    return out[0], out[1]


def calibrate(log: Log) -> Calibration:
    blur, v50 = fit_blur(log)
    range_std, bearing_std = fit_noise(log)
    seen = log.in_view > 0
    return Calibration(
        blur=blur,
        v50=v50,
        range_std=range_std,
        bearing_std=bearing_std,
        frames=len(log.t),
        in_view=int(log.in_view.sum()),
        detected=int(log.detected.sum()),
        speeds=(float(log.speed[seen].min()), float(log.speed[seen].max())),
        source=log.source,
    )


# --- the robot file's sensor section ---------------------------------------------------------
_SECTION = re.compile(r"^\s*\[([A-Za-z0-9_]+)\]")


def _key_line(key: str, e: Estimate, digits: int) -> str:
    g = f".{digits}g"
    return f"{key} = {e.value:{g}}   # fitted, 95 % CI {e.low:{g}} .. {e.high:{g}}"


def robot_toml(cal: Calibration, base_text: str | None = None, name: str | None = None) -> str:
    """A robot file with the calibration's [blur] and, where fitted, [world] range_std and
    bearing_std, and their 95 % intervals as [ranges] (the robot as it is known: training and
    evaluation draw each episode's camera from them, trainer.config.draw_robot): `base_text` (a
    robot file) with those lines replaced, every other line kept, or a new file holding only
    them."""
    values: dict[str, dict[str, str]] = {"blur": {}, "world": {}, "ranges": {}}
    for k, e in cal.blur.items():
        values["blur"][k] = _key_line(k, e, 6)
    v50 = cal.v50
    values["ranges"]["blur_speed_scale"] = (
        f"blur_speed_scale = [{v50.low / v50.value:.4f}, {v50.high / v50.value:.4f}]"
        f"   # v50 {v50.value:.4f} m/s, 95 % CI {v50.low:.4f} .. {v50.high:.4f}"
    )
    for k, e in (("range_std", cal.range_std), ("bearing_std", cal.bearing_std)):
        if e is not None:
            values["world"][k] = _key_line(k, e, 4)
            values["ranges"][k] = f"{k} = [{e.low:.4g}, {e.high:.4g}]   # its 95 % CI"
    head = (
        f"# [blur] and the camera's noise fitted by blurnav calibrate to {cal.source}: "
        f"{cal.frames} frames, {cal.in_view} landmarks in view, {cal.detected} detected, "
        f"{cal.speeds[0]:.2f}-{cal.speeds[1]:.2f} m/s"
    )
    if base_text is None:
        lines = [head, f'name = "{name or "calibrated"}"', ""]
        for section, keys in values.items():
            if keys:
                lines += [f"[{section}]", *keys.values(), ""]
        return "\n".join(lines)
    out, section, done = [head], None, {s: set() for s in values}

    def close(sec):
        if sec in values:
            out.extend(v for k, v in values[sec].items() if k not in done[sec])
            done[sec].update(values[sec])

    for line in base_text.splitlines():
        m = _SECTION.match(line)
        if m:
            close(section)
            section = m.group(1)
        elif section in values:
            key = line.split("=", 1)[0].strip() if "=" in line else None
            if key in values[section]:
                out.append(values[section][key])
                done[section].add(key)
                continue
        out.append(line)
    close(section)
    for sec, keys in values.items():
        if keys and not done[sec]:
            out += ["", f"[{sec}]", *keys.values()]
    text = "\n".join(out) + "\n"
    tomllib.loads(text)  # a robot file still
    return text


# --- a log from the simulator ----------------------------------------------------------------
SIM_SPEEDS = tuple(round(0.05 * i, 2) for i in range(1, 13))
"""Target speeds the simulated log drives at, m/s: both plateaus of the paper's camera."""


def simulate_log(cfg, scenario, seed: int, speeds=SIM_SPEEDS, frames_per_speed: int = 200) -> Log:
    """The log the simulated camera writes while the robot drives `scenario` at each of
    `speeds` (constant target velocity), one episode of world seed `seed + i` per speed, at most
    `frames_per_speed` frames each (the one tick loop, trainer.loop.Episode)."""
    from blurnav.runtime_py.policies import ConstantPolicy
    from blurnav.trainer.loop import Episode, InProcess, make_navigator

    t_all, v_all, n_all, m_all, dets = [], [], [], [], []
    t0 = 0.0
    for i, speed in enumerate(speeds):
        nav = make_navigator(cfg, scenario, ConstantPolicy(speed), "py")
        ep = Episode(cfg, scenario, seed + i, InProcess(nav))
        world = ep.world
        for _ in range(frames_per_speed):
            ep.observe()
            t = t0 + world.t
            rows = ep.readings.observation.rows
            x, y, th = world._pose()
            t_all.append(t)
            v_all.append(world.frame_speed)
            n_all.append(world.in_view)
            m_all.append(len(rows))
            if len(rows):
                dx, dy = rows[:, 0] - x, rows[:, 1] - y
                fx = math.cos(th) * dx + math.sin(th) * dy
                fy = -math.sin(th) * dx + math.cos(th) * dy
                true = np.stack([np.hypot(fx, fy), np.arctan2(fy, fx)], axis=1)
                at = np.full((len(rows), 1), t)
                dets.append(np.concatenate([at, rows[:, 2:4], true], axis=1))
            if ep.act() is not None:
                break
        ep.transport.finish()
        t0 = t_all[-1] + cfg.world.dt
    return Log(
        np.array(t_all),
        np.array(v_all),
        np.array(n_all, dtype=np.int64),
        np.array(m_all, dtype=np.int64),
        np.concatenate(dets) if dets else np.empty((0, 5)),
        source=f"simulated {scenario.name}, seed {seed}",
    )
