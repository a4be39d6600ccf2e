"""Scenarios as data: start pose, waypoints, walls and the mapped floor area (TOML files)."""

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

__all__ = ["SCENARIO_DIR", "Scenario", "ScenarioError", "load_scenario"]

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "configs" / "scenarios"

Point = tuple[float, float]
Rect = tuple[float, float, float, float]


class ScenarioError(ValueError):
    """A scenario file is missing or malformed."""


@dataclass(frozen=True)
class Scenario:
    name: str
    timeout_s: float
    """An episode still running after this much simulated time ends as a failure."""
    start: tuple[float, float, float]
    """Nominal start pose (x, y, theta), world frame."""
    waypoints: tuple[Point, ...]
    """Goals after the start, in order; the last one is the destination."""
    walls: tuple[tuple[Point, Point], ...]
    mapped: tuple[Rect, ...]
    """Rectangles (xmin, ymin, xmax, ymax) covered by floor landmarks."""
    leaving_map_fails: bool
    """If true, leaving the mapped area (beyond world.lost_margin) ends the episode as a failure."""
    landmark_density: float | None = None
    """Landmarks per m² of this world (optional key; the generated worlds set it); None: the
    config's world.landmark_density."""

    @property
    def path_length(self) -> float:
        pts = [self.start[:2], *self.waypoints]
        return sum(math.dist(a, b) for a, b in zip(pts, pts[1:], strict=False))

    def distance_outside_map(self, x: float, y: float) -> float:
        """Distance (m) from (x, y) to the nearest mapped rectangle; 0 inside."""
        best = math.inf
        for x0, y0, x1, y1 in self.mapped:
            dx = max(x0 - x, 0.0, x - x1)
            dy = max(y0 - y, 0.0, y - y1)
            best = min(best, math.hypot(dx, dy))
        return best


MAX_TIMEOUT_S = 86_400.0
"""A day of simulated time: a longer episode is a typo (an infinite one would never end)."""

_KEYS = {"name", "timeout_s", "start", "waypoints", "walls", "mapped", "leaving_map_fails"}
_OPTIONAL = {"landmark_density"}
MAX_DENSITY = 1000.0
"""Landmarks per m², world.landmark_density's own bound."""


def _floats(value, n: int, what: str, where: str) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != n:
        raise ScenarioError(f"{where}: {what} must be a list of {n} numbers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ScenarioError(f"{where}: {what} must hold finite numbers, got {value!r}")
        out.append(float(v))
    return tuple(out)


def read_named_toml(
    name_or_path: str | Path, folder: Path, what: str, plural: str
) -> tuple[str, dict]:
    """The tables of a TOML file named NAME (folder/NAME.toml) or given by path, and the path
    as text; one ScenarioError line for a missing file (naming the known ones) or bad TOML."""
    text = str(name_or_path)
    path = Path(text) if text.endswith(".toml") else folder / f"{text}.toml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in folder.glob("*.toml")))
        raise ScenarioError(f"{what} file not found: {path} (known {plural}: {known})")
    try:
        return str(path), tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from None


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a scenario by name (a file in configs/scenarios/) or by path to a TOML file."""
    where, data = read_named_toml(name_or_path, SCENARIO_DIR, "scenario", "scenarios")
    unknown = set(data) - _KEYS - _OPTIONAL
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {sorted(unknown)}")
    missing = _KEYS - set(data)
    if missing:
        raise ScenarioError(f"{where}: missing key(s) {sorted(missing)}")
    if not isinstance(data["name"], str) or not data["name"]:
        raise ScenarioError(f"{where}: name must be a non-empty string")
    timeout = data["timeout_s"]
    if (
        isinstance(timeout, bool)
        or not isinstance(timeout, int | float)
        or not 0 < timeout <= MAX_TIMEOUT_S
    ):
        raise ScenarioError(
            f"{where}: timeout_s must be a number in (0, {MAX_TIMEOUT_S:g}] s, got {timeout!r}"
        )
    if not isinstance(data["leaving_map_fails"], bool):
        raise ScenarioError(f"{where}: leaving_map_fails must be true or false")
    start = _floats(data["start"], 3, "start", where)
    if not isinstance(data["waypoints"], list) or not data["waypoints"]:
        raise ScenarioError(f"{where}: waypoints must be a non-empty list of [x, y]")
    waypoints = tuple(_floats(w, 2, "a waypoint", where) for w in data["waypoints"])
    if not isinstance(data["walls"], list):
        raise ScenarioError(f"{where}: walls must be a list of segments")
    walls = []
    for seg in data["walls"]:
        if not isinstance(seg, list) or len(seg) != 2:
            raise ScenarioError(f"{where}: a wall must be [[x0, y0], [x1, y1]], got {seg!r}")
        walls.append(
            (_floats(seg[0], 2, "a wall end", where), _floats(seg[1], 2, "a wall end", where))
        )
    if not isinstance(data["mapped"], list) or not data["mapped"]:
        raise ScenarioError(f"{where}: mapped must be a non-empty list of rectangles")
    mapped = []
    for r in data["mapped"]:
        x0, y0, x1, y1 = _floats(r, 4, "a mapped rectangle", where)
        if not (x1 > x0 and y1 > y0):
            raise ScenarioError(
                f"{where}: mapped rectangle {r!r} must have xmax > xmin, ymax > ymin"
            )
        mapped.append((x0, y0, x1, y1))
    density = data.get("landmark_density")
    if density is not None and (
        isinstance(density, bool)
        or not isinstance(density, int | float)
        or not 0 < density <= MAX_DENSITY
    ):
        raise ScenarioError(
            f"{where}: landmark_density must be a number in (0, {MAX_DENSITY:g}] per m², "
            f"got {density!r}"
        )
    return Scenario(
        name=data["name"],
        timeout_s=float(timeout),
        start=start,  # type: ignore[arg-type]
        waypoints=waypoints,  # type: ignore[arg-type]
        walls=tuple(walls),  # type: ignore[arg-type]
        mapped=tuple(mapped),
        leaving_map_fails=data["leaving_map_fails"],
        landmark_density=None if density is None else float(density),
    )
