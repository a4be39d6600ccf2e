"""Scenarios as data: start pose, waypoints, walls and the mapped floor area (TOML files)."""

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from blurnav.protocol.inputs import InputError, load_toml

__all__ = [
    "ROOM_MAX",
    "ROOM_RESOLUTION",
    "SCENARIO_DIR",
    "Scenario",
    "ScenarioError",
    "check_geometry",
    "leg_rooms",
    "load_scenario",
    "outline",
]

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


SLOWEST = 0.1
"""m/s, the slowest action: a world's timeout leaves room to drive its path at it (1.5 x the
path at SLOWEST, plus 30 s)."""


def path_timeout(length: float) -> float:
    """The timeout of a world whose path is `length` m long."""
    return float(math.ceil(1.5 * length / SLOWEST + 30.0))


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
    if not path.exists() and not path.is_symlink():
        known = ", ".join(sorted(p.stem for p in folder.glob("*.toml")))
        raise ScenarioError(f"{what} file not found: {path} (known {plural}: {known})")
    try:
        return str(path), load_toml(path, what)
    except InputError as e:
        raise ScenarioError(str(e)) from None


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a scenario by name (a file in configs/scenarios/) or by path to a TOML file."""
    where, data = read_named_toml(name_or_path, SCENARIO_DIR, "scenario", "scenarios")
    unknown = set(data) - _KEYS - _OPTIONAL
    if unknown and "kind" in data and not set(data) & {"start", "waypoints"}:
        raise ScenarioError(
            f"{where}: a family of worlds (it has 'kind'), not a scenario: give it as a family "
            "(blurnav's --family)"
        )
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
    scenario = Scenario(
        name=data["name"],
        timeout_s=float(timeout),
        start=start,  # type: ignore[arg-type]
        waypoints=waypoints,  # type: ignore[arg-type]
        walls=tuple(walls),  # type: ignore[arg-type]
        mapped=tuple(mapped),
        leaving_map_fails=data["leaving_map_fails"],
        landmark_density=None if density is None else float(density),
    )
    check_geometry(scenario, where)
    return scenario


_PATH_STEP = 0.05
"""m between the points along a leg checked to lie on the mapped floor."""


def _cross(o: Point, a: Point, b: Point) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _segments_meet(a: Point, b: Point, c: Point, d: Point, eps: float = 1e-9) -> bool:
    """Whether the closed segments ab and cd have a point in common (touching counts)."""

    def on(p: Point, q: Point, r: Point) -> bool:  # r on segment pq, given collinear
        return min(p[0], q[0]) - eps <= r[0] <= max(p[0], q[0]) + eps and (
            min(p[1], q[1]) - eps <= r[1] <= max(p[1], q[1]) + eps
        )

    d1, d2 = _cross(c, d, a), _cross(c, d, b)
    d3, d4 = _cross(a, b, c), _cross(a, b, d)
    if ((d1 > eps and d2 < -eps) or (d1 < -eps and d2 > eps)) and (
        (d3 > eps and d4 < -eps) or (d3 < -eps and d4 > eps)
    ):
        return True
    return (
        (abs(d1) <= eps and on(c, d, a))
        or (abs(d2) <= eps and on(c, d, b))
        or (abs(d3) <= eps and on(a, b, c))
        or (abs(d4) <= eps and on(a, b, d))
    )


def check_geometry(s: Scenario, where: str) -> None:
    """One ScenarioError line, before any episode, for a world the robot cannot drive: the
    start or a waypoint off the mapped floor, a leg that leaves it (every _PATH_STEP), or a
    leg that meets a wall (the robot drives straight from one waypoint to the next)."""
    points = [s.start[:2], *s.waypoints]
    names = ["the start", *(f"waypoint {i + 1}" for i in range(len(s.waypoints)))]
    for name, p in zip(names, points, strict=True):
        if s.distance_outside_map(*p) > 1e-9:
            raise ScenarioError(
                f"{where}: {name} ({p[0]:g}, {p[1]:g}) is outside the mapped area "
                f"{[list(r) for r in s.mapped]}"
            )
    for i, (a, b) in enumerate(zip(points, points[1:], strict=False)):
        leg = f"the leg from {names[i]} ({a[0]:g}, {a[1]:g}) to {names[i + 1]} ({b[0]:g}, {b[1]:g})"
        for w in s.walls:
            if _segments_meet(a, b, w[0], w[1]):
                raise ScenarioError(
                    f"{where}: {leg} meets the wall {[list(w[0]), list(w[1])]}: no straight path"
                )
        n = max(1, math.ceil(math.dist(a, b) / _PATH_STEP))
        for k in range(1, n):
            x, y = a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n
            if s.distance_outside_map(x, y) > 1e-9:
                raise ScenarioError(f"{where}: {leg} leaves the mapped area at ({x:.2f}, {y:.2f})")


def outline(rects) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The walls around the union of axis-aligned rectangles: each edge, less its parts inside
    another rectangle; an edge two rectangles share is kept once."""
    walls = set()
    for i, (x0, y0, x1, y1) in enumerate(rects):
        edges = [("h", y0, x0, x1), ("h", y1, x0, x1), ("v", x0, y0, y1), ("v", x1, y0, y1)]
        for axis, c, lo, hi in edges:
            pieces = [(lo, hi)]
            for j, (a0, b0, a1, b1) in enumerate(rects):
                if j == i:
                    continue
                # the other's open interior along this edge, if the edge line crosses it
                inside = b0 < c < b1 if axis == "h" else a0 < c < a1
                if not inside:
                    continue
                s, e = (a0, a1) if axis == "h" else (b0, b1)
                pieces = [
                    p for lo_, hi_ in pieces for p in ((lo_, min(hi_, s)), (max(lo_, e), hi_))
                ]
                pieces = [(p, q) for p, q in pieces if q - p > 1e-9]
            for p, q in pieces:
                seg = ((p, c), (q, c)) if axis == "h" else ((c, p), (c, q))
                walls.add(tuple(tuple(round(v, 9) for v in pt) for pt in seg))
    return sorted(walls)


ROOM_MAX = 5.0
"""m: the room beside a leg with nothing to bound it (no walls, leaving the map allowed)."""
_ROOM_STEP = 0.1
"""m between the points along a leg where the room is measured."""
ROOM_RESOLUTION = 1.0 / 64.0
"""m: rooms are rounded to this (at least one step), the resolution of the WAYPOINT frame's Room
signal (protocol/blurnav.dbc), so the controller on the bus reads the rooms the simulator has."""


def _ray_hits(p: np.ndarray, u: np.ndarray, segments) -> np.ndarray:
    """Distance from each point p[i] along the unit direction u[i] to the first of `segments`
    it meets (inf where none), for points (N, 2) and segments [((ax, ay), (bx, by)), ...]."""
    if not segments:
        return np.full(len(p), np.inf)
    seg = np.asarray(segments, dtype=float)  # (M, 2, 2)
    a, e = seg[:, 0], seg[:, 1] - seg[:, 0]  # (M, 2)
    den = u[:, None, 0] * e[None, :, 1] - u[:, None, 1] * e[None, :, 0]  # (N, M)
    w = a[None] - p[:, None]  # (N, M, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / den  # along the ray
        s = (w[..., 0] * u[:, None, 1] - w[..., 1] * u[:, None, 0]) / den  # along the segment
    hit = (np.abs(den) > 1e-12) & (t > 1e-9) & (s >= -1e-9) & (s <= 1.0 + 1e-9)
    return np.where(hit, t, np.inf).min(axis=1)


def leg_rooms(scenario: Scenario, lost_margin: float) -> tuple[float, ...]:
    """The room beside each leg, m, one per waypoint (the leg that ends at it): the least
    distance, square to the leg on either side, from the path to a wall, or, where leaving the
    map fails, to the mapped area's edge plus `lost_margin`; measured every _ROOM_STEP along
    the leg, capped at ROOM_MAX, rounded to ROOM_RESOLUTION. A corridor's legs on its centre line
    get its half width."""
    edges = outline(scenario.mapped) if scenario.leaving_map_fails else []
    rooms = []
    points = [scenario.start[:2], *scenario.waypoints]
    for a, b in zip(points, points[1:], strict=False):
        length = math.dist(a, b)
        if length == 0.0:
            rooms.append(ROOM_MAX)  # a multiple of ROOM_RESOLUTION
            continue
        u = np.array([b[0] - a[0], b[1] - a[1]]) / length
        k = np.linspace(0.0, length, max(1, math.ceil(length / _ROOM_STEP)) + 1)
        p = np.concatenate([np.asarray(a) + k[:, None] * u] * 2)
        normal = np.array([-u[1], u[0]])
        n = np.concatenate([np.tile(normal, (len(k), 1)), np.tile(-normal, (len(k), 1))])
        room = min(
            ROOM_MAX,
            float(_ray_hits(p, n, list(scenario.walls)).min()),
            float(_ray_hits(p, n, edges).min()) + lost_margin,
        )
        rooms.append(max(1, round(room / ROOM_RESOLUTION)) * ROOM_RESOLUTION)
    return tuple(rooms)
