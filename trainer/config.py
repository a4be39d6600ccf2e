"""Load and validate the one config file (TOML) into the parameter dataclasses of every part.

Every key must be known, present and in range: a malformed config is refused with one line that
names the file, the key and what is wrong; nothing falls back to a silent default.
"""

import dataclasses
import math
import os
import re
import tomllib
import types
import typing
from dataclasses import dataclass
from pathlib import Path

from blurnav.protocol.inputs import InputError, load_toml
from blurnav.protocol.params import CanParams, Cia402Params
from blurnav.runtime_py.params import (
    ControllerParams,
    FilterParams,
    PolicyParams,
    RobotGeometry,
)
from blurnav.sim.params import BlurParams, RobotParams, WorldParams
from blurnav.trainer.params import LearningParams

__all__ = [
    "DEFAULT_CONFIG",
    "DEFAULT_DRIVES",
    "Config",
    "ConfigError",
    "RANGE_KEYS",
    "draw_robot",
    "load_config",
    "load_drives",
]

DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "configs" / "blurnav.toml"


class ConfigError(ValueError):
    """The config file is missing, malformed, or holds an unknown or out-of-range value."""


@dataclass(frozen=True)
class Config:
    world: WorldParams
    blur: BlurParams
    robot: RobotParams
    filter: FilterParams
    controller: ControllerParams
    policy: PolicyParams
    learning: LearningParams
    can: CanParams
    source: str = ""
    """The file it was read from."""
    raw: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)
    """The TOML tables after overrides, as loaded (stored in policy artifacts)."""
    ranges: dict = dataclasses.field(default_factory=dict, compare=False)
    """The robot file's [ranges]: what the true robot may be, {key: (low, high)} (RANGE_KEYS);
    `draw_robot` draws one for an episode's world. Empty without a robot file that has them."""

    @property
    def cache_raw(self) -> dict:
        """`raw` as the name of a cached result sees it: keys added to the config after results
        were cached are left out while they hold the value that reproduces the earlier
        behaviour (ADDED_OFF), so adding a switched-off feature does not orphan every cache."""
        raw = {k: dict(v) if isinstance(v, dict) else v for k, v in self.raw.items()}
        for section, switch, off, keys in ADDED_OFF:
            tab = raw.get(section, {})
            if tab.get(switch) == off:
                for k in (switch, *keys):
                    tab.pop(k, None)
        return raw

    @property
    def learning_per_decision(self) -> LearningParams:
        """[learning] with gamma and lambda per policy decision (learning.discount_period)."""
        return self.learning.per_decision(self.policy.decision_period)

    @property
    def decision_ticks(self) -> int:
        """Control ticks per policy decision."""
        return round(self.policy.decision_period / self.world.dt)

    @property
    def geometry(self) -> RobotGeometry:
        r = self.robot
        return RobotGeometry(r.wheel_base, r.camera_offset, r.max_wheel_speed)


# (section, switch key, its off value, the keys that only matter when it is on)
ADDED_OFF = (
    ("world", "stop_refire_s", 0.0, ()),
    ("filter", "recover_frames", 0, ("recover_std_xy", "recover_std_theta")),
    ("learning", "average_last", 0, ()),
    ("learning", "traces", "replacing", ()),
    ("learning", "discount_period", 0.0, ()),
    ("learning", "goal_distance", "waypoint", ()),
    ("learning", "last_leg", False, ()),
    ("learning", "room", False, ()),
    ("learning", "lost", "timeout", ()),
)

SECTIONS: dict[str, type] = {
    "world": WorldParams,
    "blur": BlurParams,
    "robot": RobotParams,
    "filter": FilterParams,
    "controller": ControllerParams,
    "policy": PolicyParams,
    "learning": LearningParams,
    "can": CanParams,
}


def _check_number(value, f: dataclasses.Field, where: str, integer: bool):
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where}: must be a number, got {value!r}")
    if integer and not isinstance(value, int):
        raise ConfigError(f"{where}: must be an integer, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{where}: must be finite, got {value!r}")
    m = f.metadata
    if "min" in m:
        if m.get("min_open") and not value > m["min"]:
            raise ConfigError(f"{where}: must be > {m['min']}, got {value!r}")
        if not value >= m["min"]:
            raise ConfigError(f"{where}: must be >= {m['min']}, got {value!r}")
    if "max" in m and not value <= m["max"]:
        raise ConfigError(f"{where}: must be <= {m['max']}, got {value!r}")
    return int(value) if integer else float(value)


def _convert(value, f: dataclasses.Field, hint, where: str):
    origin = typing.get_origin(hint)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: must be true or false, got {value!r}")
        return value
    if hint is int or hint is float:
        return _check_number(value, f, where, hint is int)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: must be a string, got {value!r}")
        return value
    if origin is tuple:
        (item,) = {a for a in typing.get_args(hint) if a is not Ellipsis}
        if not isinstance(value, list) or not value:
            raise ConfigError(f"{where}: must be a non-empty list, got {value!r}")
        return tuple(_check_number(v, f, f"{where}[{i}]", item is int) for i, v in enumerate(value))
    if isinstance(hint, types.UnionType):
        raise ConfigError(f"{where}: union types are not supported in configs")
    raise ConfigError(f"{where}: unsupported field type {hint!r}")


def build_section(cls: type, data, where: str):
    """Build dataclass `cls` from a TOML table, refusing unknown, missing or out-of-range keys."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: must be a table")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(fields)})")
    missing = [k for k in fields if k not in data]
    if missing:
        raise ConfigError(f"{where}: missing key {missing[0]!r}")
    kwargs = {k: _convert(data[k], fields[k], hints[k], f"{where}.{k}") for k in fields}
    try:
        return cls(**kwargs)
    except ValueError as e:
        raise ConfigError(f"{where}: {e}") from None


def _parse_override(text: str):
    key, sep, raw = text.partition("=")
    if not sep or "." not in key:
        raise ConfigError(f"override must look like section.key=value, got {text!r}")
    section, _, name = key.strip().partition(".")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        hint = ""
        if re.fullmatch(r"[A-Za-z_][\w.-]*", raw.strip()):  # a bare word: a string unquoted
            hint = f" (a string is quoted in TOML: '{key.strip()}=\"{raw.strip()}\"' in a shell)"
        raise ConfigError(f"override {text!r}: value is not a TOML value{hint}") from None
    return section, name, value


def _load_toml(path: Path, what: str) -> dict:
    """The TOML tables of `path`, or one ConfigError line: not found, not TOML, not UTF-8."""
    try:
        return load_toml(path, what)
    except InputError as e:
        raise ConfigError(str(e)) from None


def _read_toml(path: Path, chain: tuple[Path, ...]) -> dict:
    """The TOML of `path`. A top-level `base = "FILE"` (relative to `path`) reads FILE first and
    lets `path` change only keys FILE has: a variant config names just what it changes."""
    data = _load_toml(path, "config")
    if "base" not in data:
        return data
    base = data.pop("base")
    if not isinstance(base, str):
        raise ConfigError(f"{path}: base must be a file name, got {base!r}")
    base_path = Path(os.path.realpath(path.parent / base))
    here = Path(os.path.realpath(path))
    if base_path in chain or base_path == here:
        raise ConfigError(f"{path}: base {base!r} includes itself")
    merged = _read_toml(base_path, (*chain, here))
    for section, table in data.items():
        if not isinstance(table, dict) or not isinstance(merged.get(section), dict):
            raise ConfigError(f"{path}: [{section}] is not a section of its base {base_path}")
        for key, value in table.items():
            if key not in merged[section]:
                raise ConfigError(f"{path}: unknown key {key!r} in [{section}] of {base_path}")
            merged[section][key] = value
    return merged


ROBOT_DIR = DEFAULT_CONFIG.parent / "robots"
ROBOT_WORLD_KEYS = (
    "dt",
    "yaw_error_deg_per_m",
    "wheel_slip_rel",
    "wheel_slip_abs",
    "range_std",
    "bearing_std",
)
"""The [world] keys a robot file may set: the camera's period, its odometry's and its camera's
errors. The rest of [world] is the floor's and the simulation's."""


RANGE_KEYS = {
    "blur_speed_scale": None,
    "yaw_error_deg_per_m": "world",
    "wheel_slip_rel": "world",
    "wheel_slip_abs": "world",
    "range_std": "world",
    "bearing_std": "world",
    "mass": "robot",
    "max_accel": "robot",
    "max_rot_accel": "robot",
}
"""The keys a robot file's [ranges] may give as [low, high], and the config section each one
draws in (the true robot's, which the simulator uses; the onboard filter and controller keep the
point values). blur_speed_scale stretches eq. 13 along the speed axis (s2 divided by it): a
camera whose detection falls at that many times the point estimate's speed."""
BLUR_SCALE = (0.25, 4.0)


def _check_ranges(path: Path, table) -> dict:
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: [ranges] must be a table of key = [low, high]")
    out = {}
    for key, value in table.items():
        if key not in RANGE_KEYS:
            raise ConfigError(
                f"{path}: [ranges] {key!r} is not a key a robot may vary "
                f"(known: {', '.join(RANGE_KEYS)})"
            )
        ok = (
            isinstance(value, list)
            and len(value) == 2
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
            and all(math.isfinite(v) for v in value)
            and value[0] <= value[1]
        )
        if not ok:
            raise ConfigError(f"{path}: [ranges] {key} must be [low, high], low <= high")
        section = RANGE_KEYS[key]
        if section is None:
            if not (BLUR_SCALE[0] <= value[0] and value[1] <= BLUR_SCALE[1]):
                raise ConfigError(f"{path}: [ranges] {key} must lie in {list(BLUR_SCALE)}")
        else:
            cls = SECTIONS[section]
            f = {x.name: x for x in dataclasses.fields(cls)}[key]
            for v in value:  # both ends must be values the section accepts
                _check_number(v, f, f"{path} [ranges] {key}", False)
        out[key] = (float(value[0]), float(value[1]))
    return out


def draw_robot(cfg: Config, seed: int) -> Config:
    """The true robot of the episode of `seed`: each key of cfg.ranges drawn uniformly in its
    range (from its own stream, so the world's draws stay those of the seed), the rest of the
    config as it is. cfg itself without ranges."""
    if not cfg.ranges:
        return cfg
    import numpy as np

    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x0B07]))
    changes: dict[str, dict] = {"world": {}, "robot": {}}
    blur = cfg.blur
    for key, (lo, hi) in sorted(cfg.ranges.items()):
        v = float(rng.uniform(lo, hi))
        if RANGE_KEYS[key] is None:
            blur = dataclasses.replace(blur, s2=blur.s2 / v)
        else:
            changes[RANGE_KEYS[key]][key] = v
    return dataclasses.replace(
        cfg,
        blur=blur,
        world=dataclasses.replace(cfg.world, **changes["world"]),
        robot=dataclasses.replace(cfg.robot, **changes["robot"]),
    )


def apply_robot(data: dict, robot: str | Path) -> dict:
    """A robot file (configs/robots/*.toml, or a path) over the config's tables: `name`, and the
    tables [robot] (body, wheels, limits, the camera's footprint), [blur] (eq. 13, the camera's
    detection model) and [world] with ROBOT_WORLD_KEYS only, each key one the config has; returns
    its [ranges] (RANGE_KEYS), checked. One ConfigError line for anything else."""
    path = Path(robot)
    if not path.suffix and not path.exists():
        path = ROBOT_DIR / f"{robot}.toml"
    r = _load_toml(path, "robot file")
    allowed = {"robot": None, "blur": None, "world": ROBOT_WORLD_KEYS}
    ranges = {}
    for key, table in r.items():
        if key == "ranges":
            ranges = _check_ranges(path, table)
            continue
        if key == "name":
            if not isinstance(table, str) or not table:
                raise ConfigError(f"{path}: name must be a non-empty string")
            continue
        if key not in allowed or not isinstance(table, dict):
            raise ConfigError(
                f"{path}: a robot file has name, [robot], [blur], [world] and [ranges] "
                f"({', '.join(ROBOT_WORLD_KEYS)}); got {key!r}"
            )
        for name, value in table.items():
            ok = allowed[key]
            if name not in data.get(key, {}) or (ok is not None and name not in ok):
                raise ConfigError(f"{path}: [{key}] {name!r} is not a key a robot file sets")
            data[key][name] = value
    return ranges


def load_config(
    path: str | Path | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    robot: str | Path | None = None,
) -> Config:
    """Load the config (default configs/blurnav.toml; a top-level `base` reads another config
    first, see _read_toml), then the robot file over it (apply_robot), then apply
    `section.key=value` overrides."""
    path = Path(path) if path is not None else DEFAULT_CONFIG
    data = _read_toml(path, ())
    ranges = {}
    if robot is not None:
        ranges = apply_robot(data, robot)
    for text in overrides:
        section, name, value = _parse_override(text)
        if not isinstance(data.get(section), dict):
            raise ConfigError(f"override {text!r}: no section [{section}] in {path}")
        if name not in data[section]:
            raise ConfigError(f"override {text!r}: unknown key {name!r} in [{section}]")
        data[section][name] = value
    known = set(SECTIONS)
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(
            f"{path}: unknown section [{unknown[0]}] (known: {', '.join(sorted(known))})"
        )
    built = {}
    for name, cls in SECTIONS.items():
        if name not in data:
            raise ConfigError(f"{path}: missing section [{name}]")
        built[name] = build_section(cls, data[name], f"{path} [{name}]")
    source = str(path) if robot is None else f"{path} with the robot {robot}"
    if ranges:  # in the raw tables too: an artifact, a cache key and a run id see them
        data["ranges"] = {k: list(v) for k, v in ranges.items()}
    cfg = Config(**built, source=source, raw=data, ranges=ranges)
    ratio = cfg.policy.decision_period / cfg.world.dt
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ConfigError(
            f"{path} [policy].decision_period: {cfg.policy.decision_period} s is not a whole "
            f"number of world.dt = {cfg.world.dt} s"
        )
    if max(cfg.policy.actions) > cfg.robot.max_wheel_speed:
        raise ConfigError(
            f"{path} [policy].actions: {max(cfg.policy.actions)} m/s exceeds robot.max_wheel_speed"
        )
    return cfg


DEFAULT_DRIVES = DEFAULT_CONFIG.parent / "drives" / "cia402.toml"


def load_drives(path: str | Path | None = None) -> Cia402Params:
    """The CiA 402 drive file (default configs/drives/cia402.toml): one [cia402] section, every
    key known, present and in range, or one ConfigError line naming the file and the key."""
    path = Path(path) if path is not None else DEFAULT_DRIVES
    data = _load_toml(path, "drive")
    if set(data) != {"cia402"}:
        extra = sorted(set(data) - {"cia402"})
        what = f"unknown section [{extra[0]}]" if extra else "missing section [cia402]"
        raise ConfigError(f"{path}: {what} (a drive file has one section, [cia402])")
    from blurnav.protocol.codec import cia402_collisions  # cantools: only for drive files

    drives = build_section(Cia402Params, data["cia402"], f"{path} [cia402]")
    clash = cia402_collisions(drives)
    if clash:
        raise ConfigError(
            f"{path} [cia402]: {clash[0]} (protocol/blurnav.dbc); choose other node ids"
        )
    return drives
