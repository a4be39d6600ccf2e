"""Worlds drawn from a family: a TOML of ranges (corridor width, leg lengths, landmark density,
number of waypoints, walls or open mapped bands) and a seed give the same scenario every time.

A world is a path of straight, axis-aligned legs from the start, each turning 90° left or right
from the one before. Around each leg lies a band of the family's width, carrying landmarks; in a
`corridor` family the band's outline is walled (the outline of the union of the bands), in an
`open` family there are no walls and leaving the bands by more than world.lost_margin fails, as
outdoors. A leg that would come within `MIN_GAP` of a band other than its neighbours is drawn
again, so corridors never merge; the path runs along the bands' centre lines, so every waypoint
is reachable with the band's half width of room on each side.

Family file keys: name, kind ("corridor" or "open"), legs [min, max] (integers: the waypoints
after the start), leg_length [min, max] m, width [min, max] m, landmark_density [min, max] /m²;
each range is drawn uniformly per world (the width and density once per world, a length per leg).
"""

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from blurnav.sim.scenario import (
    MAX_DENSITY,
    Scenario,
    ScenarioError,
    outline,
    path_timeout,
    read_named_toml,
)

__all__ = [
    "FAMILIES",
    "FAMILY_DIR",
    "MIN_GAP",
    "Family",
    "MapFamily",
    "family_from_dict",
    "generate",
    "load_family",
    "scenario_toml",
    "world_for",
]

FAMILY_DIR = Path(__file__).resolve().parent.parent / "configs" / "families"
MIN_GAP = 1.0
"""m: the least distance between two bands that are not neighbours along the path."""
END_MARGIN = 1.0
"""m of band behind the start and beyond the goal."""
MIN_WIDTH = 1.0
"""m: the 0.38 m robot with 0.31 m on each side, about twice its stop distance."""
MAX_TRIES = 200
"""Draws of one leg before its path is drawn again, and of a path before the family is refused
as too crowded to draw from."""

_KINDS = ("corridor", "open", "map")
_KEYS = {"name", "kind", "legs", "leg_length", "width", "landmark_density"}
_MAP_KEYS = {"name", "kind", "map", "clearance", "distance", "landmark_density"}


@dataclass(frozen=True)
class Family:
    name: str
    kind: str
    legs: tuple[int, int]
    leg_length: tuple[float, float]
    width: tuple[float, float]
    landmark_density: tuple[float, float]


@dataclass(frozen=True)
class MapFamily:
    """Worlds on one occupancy map (sim.occupancy.family_world): a start and goal drawn per
    world. Its file: name, kind = "map", map (a map_server YAML file, relative to the family
    file), clearance (m a path keeps from walls), distance [min, max] (m between start and
    goal, in a straight line), landmark_density [min, max] /m²."""

    name: str
    kind: str
    map: str
    """The map's YAML file, absolute."""
    map_sha256: str
    """Its digest (sim.occupancy.map_digest) when the family was read: an edited map is refused."""
    clearance: float
    distance: tuple[float, float]
    landmark_density: tuple[float, float]


FAMILIES = (Family, MapFamily)
"""The types of a family: generated corridors and bands, or worlds on a map."""


def _range(data, key: str, where: str, lo: float, hi: float, integer: bool = False):
    v = data[key]
    ok = isinstance(v, list) and len(v) == 2
    ok = ok and all(not isinstance(x, bool) and isinstance(x, int | float) for x in v)
    if ok and integer:
        ok = all(isinstance(x, int) for x in v)
    if not ok or not all(math.isfinite(x) for x in v) or not (lo <= v[0] <= v[1] <= hi):
        kind = "integers" if integer else "numbers"
        raise ScenarioError(
            f"{where}: {key} must be [min, max], {kind} with {lo:g} <= min <= max <= {hi:g}, "
            f"got {v!r}"
        )
    return (int(v[0]), int(v[1])) if integer else (float(v[0]), float(v[1]))


def load_family(name_or_path: str | Path) -> Family:
    """A family by name (a file in configs/families/) or by path; one ScenarioError line for a
    missing, malformed or out-of-range file."""
    where, data = read_named_toml(name_or_path, FAMILY_DIR, "family", "families")
    return family_from_dict(data, where)


def family_from_dict(data, where: str) -> Family:
    """A family from its keys (a family file's tables, or a policy file's copy of them), checked
    as load_family checks a file: one ScenarioError line naming `where`."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: a family must be a table of {', '.join(sorted(_KEYS))}")
    if data.get("kind") == "map":
        return _map_family(data, where)
    if "kind" not in data and {"start", "waypoints"} <= set(data):
        raise ScenarioError(
            f"{where}: a scenario (it has start and waypoints), not a family of worlds: give it "
            "as a scenario (blurnav's --scenario)"
        )
    if set(data) != _KEYS:
        extra, missing = sorted(set(data) - _KEYS), sorted(_KEYS - set(data))
        raise ScenarioError(f"{where}: unknown key(s) {extra}, missing key(s) {missing}")
    if not isinstance(data["name"], str) or not data["name"]:
        raise ScenarioError(f"{where}: name must be a non-empty string")
    if data["kind"] not in _KINDS:
        raise ScenarioError(f"{where}: kind must be one of {', '.join(_KINDS)}")
    return Family(
        name=data["name"],
        kind=data["kind"],
        legs=_range(data, "legs", where, 1, 20, integer=True),
        leg_length=_range(data, "leg_length", where, 1.0, 100.0),
        width=_range(data, "width", where, MIN_WIDTH, 20.0),
        landmark_density=_range(data, "landmark_density", where, 1.0, MAX_DENSITY),
    )


def _map_family(data: dict, where: str) -> MapFamily:
    from blurnav.sim.occupancy import map_digest

    given = set(data) - {"map_sha256"}  # a policy file's copy carries the digest
    if given != _MAP_KEYS:
        extra, missing = sorted(given - _MAP_KEYS), sorted(_MAP_KEYS - given)
        raise ScenarioError(f"{where}: unknown key(s) {extra}, missing key(s) {missing}")
    if not isinstance(data["name"], str) or not data["name"]:
        raise ScenarioError(f"{where}: name must be a non-empty string")
    if not isinstance(data["map"], str) or not data["map"]:
        raise ScenarioError(f"{where}: map must be a map_server YAML file name")
    path = Path(data["map"])
    if not path.is_absolute():
        path = Path(where).parent / path
    path = Path(os.path.realpath(path))
    c = data["clearance"]
    if isinstance(c, bool) or not isinstance(c, int | float) or not 0.05 <= c <= 5.0:
        raise ScenarioError(f"{where}: clearance must be a number in [0.05, 5] m, got {c!r}")
    digest = map_digest(path)
    recorded = data.get("map_sha256", digest)
    if recorded != digest:
        raise ScenarioError(
            f"{where}: the map {path} changed since this family was read (sha256 "
            f"{str(recorded)[:12]}, now {digest[:12]})"
        )
    return MapFamily(
        name=data["name"],
        kind="map",
        map=str(path),
        map_sha256=digest,
        clearance=float(c),
        distance=_range(data, "distance", where, 0.1, 1000.0),
        landmark_density=_range(data, "landmark_density", where, 1.0, MAX_DENSITY),
    )


def _band(a, b, half: float, start: bool, end: bool) -> tuple[float, float, float, float]:
    """The rectangle around the leg a -> b: half wide on each side, reaching half past each end
    (END_MARGIN at the path's start and end)."""
    (x0, y0), (x1, y1) = a, b
    m0 = END_MARGIN if start else half
    m1 = END_MARGIN if end else half
    if y0 == y1:  # along x
        lo, hi = (x0 - m0, x1 + m1) if x1 > x0 else (x1 - m1, x0 + m0)
        return (lo, y0 - half, hi, y0 + half)
    lo, hi = (y0 - m0, y1 + m1) if y1 > y0 else (y1 - m1, y0 + m0)
    return (x0 - half, lo, x0 + half, hi)


def _gap(r, q) -> float:
    dx = max(q[0] - r[2], r[0] - q[2], 0.0)
    dy = max(q[1] - r[3], r[1] - q[3], 0.0)
    return math.hypot(dx, dy)


def _path(rng, legs: int, lengths, half: float):
    """Points of a path of `legs` legs whose bands keep MIN_GAP from every band but their
    neighbours, or None when a leg found no room in MAX_TRIES draws (a spiral into itself)."""
    heading = 0  # quarter turns from +x; the first leg runs along +x
    points = [(0.0, 0.0)]
    for k in range(legs):
        earlier = [
            _band(points[i], points[i + 1], half, i == 0, False) for i in range(len(points) - 2)
        ]
        for _ in range(MAX_TRIES):
            h = (heading + (0 if k == 0 else int(rng.choice((-1, 1))))) % 4
            length = float(rng.uniform(*lengths))
            dx, dy = ((1, 0), (0, 1), (-1, 0), (0, -1))[h]
            x, y = points[-1]
            nxt = (round(x + dx * length, 6), round(y + dy * length, 6))
            band = _band(points[-1], nxt, max(half, END_MARGIN), k == 0, False)
            if all(_gap(band, r) >= MIN_GAP for r in earlier):
                break
        else:
            return None
        heading = h
        points.append(nxt)
    return points


def generate(family: "Family | MapFamily", seed: int) -> Scenario:
    """The world `seed` of `family`: the same seed, the same world."""
    if isinstance(family, MapFamily):
        from blurnav.sim.occupancy import family_world

        return family_world(family, seed)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x6E6176]))
    width = float(rng.uniform(*family.width))
    density = float(rng.uniform(*family.landmark_density))
    legs = int(rng.integers(family.legs[0], family.legs[1] + 1))
    half = width / 2.0
    for _ in range(MAX_TRIES):  # a path that spiralled into itself is drawn again
        points = _path(rng, legs, family.leg_length, half)
        if points is not None:
            break
    else:
        raise ScenarioError(
            f"family {family.name!r}: no room for {legs} legs in world {seed} "
            f"(legs too short for the width, MIN_GAP {MIN_GAP:g} m between bands)"
        )
    n = len(points) - 1
    mapped = tuple(_band(points[i], points[i + 1], half, i == 0, i == n - 1) for i in range(n))
    path = sum(math.dist(a, b) for a, b in zip(points, points[1:], strict=False))
    return Scenario(
        name=f"{family.name}-{seed}",
        timeout_s=path_timeout(path),
        start=(0.0, 0.0, 0.0),
        waypoints=tuple(points[1:]),
        walls=tuple(outline(mapped)) if family.kind == "corridor" else (),
        mapped=mapped,
        leaving_map_fails=family.kind == "open",
        landmark_density=density,
    )


def world_for(worlds: "Scenario | Family | tuple[Family, ...]", seed: int) -> Scenario:
    """The world of the evaluation episode of `seed`: a scenario itself, or of families the
    world `seed` of family seed mod their number (one world per episode)."""
    if isinstance(worlds, Scenario):
        return worlds
    families = (worlds,) if isinstance(worlds, FAMILIES) else tuple(worlds)
    if not families or not all(isinstance(f, FAMILIES) for f in families):
        raise ValueError(f"expected a Scenario, a Family or Families, got {worlds!r}")
    return generate(families[seed % len(families)], seed)


def scenario_toml(s: Scenario) -> str:
    """`s` as a scenario file that load_scenario reads back to the same scenario."""

    def pt(p) -> str:
        return "[" + ", ".join(repr(float(v)) for v in p) + "]"

    walls = ",\n".join(f"  [{pt(a)}, {pt(b)}]" for a, b in s.walls)
    lines = [
        f"name = {s.name!r}".replace("'", '"'),
        f"timeout_s = {s.timeout_s!r}",
        f"start = {pt(s.start)}",
        "waypoints = [" + ", ".join(pt(w) for w in s.waypoints) + "]",
        "walls = [\n" + walls + ",\n]" if s.walls else "walls = []",
        "mapped = [" + ", ".join(pt(r) for r in s.mapped) + "]",
        f"leaving_map_fails = {'true' if s.leaving_map_fails else 'false'}",
    ]
    if s.landmark_density is not None:
        lines.append(f"landmark_density = {s.landmark_density!r}")
    return "\n".join(lines) + "\n"
