"""Worlds from an occupancy map: a map as ROS/Nav2's map_server serves it (a YAML file naming a
PGM/PNG image, its resolution, origin, thresholds and negate flag), turned into a scenario.

The image is read as map_server reads it (trinary and scale modes): a pixel's value x is the mean
of its colour channels, p = (255 - x) / 255 (x / 255 with negate), occupied where
p > occupied_thresh, free where p < free_thresh, unknown otherwise. Row 0 of the image is the top
of the map; the origin is the lower-left pixel's corner (x, y, yaw), and only yaw = 0 is taken
(the scenario's mapped floor is axis-aligned rectangles).

The scenario: the mapped floor is the free cells (runs of a row joined with the same run of the
rows above into rectangles), the walls are its outline (every cell edge between a free cell and
an occupied, unknown or outside one, joined along rows and columns), and the waypoints are a
path file's points or a path planned on the grid: Dijkstra (scipy.sparse.csgraph) over the free
cells at least `clearance` from any other, 8-connected, costlier near walls so that it keeps to
the middle of a corridor, then cut to the fewest straight legs that keep that clearance.
`rasterize` draws a scenario as such a map.
"""

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from blurnav.protocol.inputs import read_input
from blurnav.sim.scenario import Scenario, ScenarioError, check_geometry, path_timeout

__all__ = [
    "MAX_CELLS",
    "OccupancyMap",
    "family_world",
    "load_map",
    "map_digest",
    "plan",
    "rasterize",
    "read_path",
    "scenario_from_map",
]

MAX_CELLS = 4096 * 4096
"""Cells a map may have (a floor of 200 m x 200 m at 5 cm); a larger image is refused unread."""
MAX_YAML_BYTES = 64 * 1024
_MODES = ("trinary", "scale")


@dataclass(frozen=True)
class OccupancyMap:
    free: np.ndarray
    """bool, rows x columns, row 0 the lowest y (the image's bottom row)."""
    resolution: float
    """m per cell."""
    origin: tuple[float, float]
    """World (x, y) of the lower-left corner of cell (0, 0)."""
    name: str

    def centre(self, row: int, col: int) -> tuple[float, float]:
        return (
            self.origin[0] + (col + 0.5) * self.resolution,
            self.origin[1] + (row + 0.5) * self.resolution,
        )

    def cell(self, x: float, y: float) -> tuple[int, int]:
        return (
            math.floor((y - self.origin[1]) / self.resolution),
            math.floor((x - self.origin[0]) / self.resolution),
        )

    def inside(self, row: int, col: int) -> bool:
        return 0 <= row < self.free.shape[0] and 0 <= col < self.free.shape[1]


def _number(doc: dict, key: str, where: str, lo: float, hi: float, default=None) -> float:
    v = doc.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float) or not (lo <= v <= hi):
        raise ScenarioError(f"{where}: {key} must be a number in [{lo:g}, {hi:g}], got {v!r}")
    return float(v)


def load_map(path: str | Path) -> OccupancyMap:
    """The map of a map_server YAML file (its image relative to the file unless absolute); one
    ScenarioError line for anything map_server would not read or this reader does not take."""
    import yaml
    from PIL import Image

    path = Path(path)
    where = str(path)
    try:
        doc = yaml.safe_load(read_input(path, "map", MAX_YAML_BYTES).decode("utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{where}: not a map_server YAML file ({type(e).__name__})") from None
    if not isinstance(doc, dict):
        raise ScenarioError(f"{where}: a map file is a YAML mapping (image, resolution, origin)")
    for key in ("image", "resolution", "origin"):
        if key not in doc:
            raise ScenarioError(f"{where}: missing {key!r} (image, resolution, origin are needed)")
    if not isinstance(doc["image"], str) or not doc["image"]:
        raise ScenarioError(f"{where}: image must be a file name, got {doc['image']!r}")
    res = _number(doc, "resolution", where, 1e-3, 10.0)
    origin = doc["origin"]
    if (
        not isinstance(origin, list)
        or len(origin) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in origin)
        or not all(math.isfinite(v) and abs(v) <= 1e6 for v in origin)
    ):
        raise ScenarioError(f"{where}: origin must be [x, y, yaw] (finite numbers), got {origin!r}")
    if origin[2] != 0:
        raise ScenarioError(
            f"{where}: origin yaw {origin[2]!r}: only unrotated maps (yaw 0) are taken"
        )
    occ = _number(doc, "occupied_thresh", where, 0.0, 1.0, 0.65)
    free_t = _number(doc, "free_thresh", where, 0.0, 1.0, 0.196)
    if not free_t < occ:
        raise ScenarioError(
            f"{where}: free_thresh {free_t:g} must be below occupied_thresh {occ:g}"
        )
    negate = doc.get("negate", 0)
    if negate not in (0, 1) or isinstance(negate, float):
        raise ScenarioError(f"{where}: negate must be 0 or 1, got {negate!r}")
    mode = doc.get("mode", "trinary")
    if mode not in _MODES:
        raise ScenarioError(f"{where}: mode {mode!r}: this reader takes {' or '.join(_MODES)}")
    image = Path(doc["image"])
    image = image if image.is_absolute() else path.parent / image
    data = read_input(image, "map image")
    try:
        with Image.open(io.BytesIO(data)) as img:
            w, h = img.size
            if w * h > MAX_CELLS:
                raise ScenarioError(f"{image}: {w} x {h} cells, more than {MAX_CELLS}")
            if img.mode not in ("1", "L", "LA", "P", "RGB", "RGBA"):
                raise ScenarioError(f"{image}: image mode {img.mode} (8-bit grey or colour taken)")
            rgb = np.asarray(img.convert("RGB"), dtype=np.float64)
    except ScenarioError:
        raise
    except Exception as e:  # Pillow's many errors for a file that is not an image
        raise ScenarioError(f"{image}: not an image Pillow reads ({type(e).__name__})") from None
    x = rgb.mean(axis=2)
    p = x / 255.0 if negate else (255.0 - x) / 255.0
    free = (p < free_t)[::-1].copy()  # row 0 = the image's bottom row = the lowest y
    if not free.any():
        raise ScenarioError(f"{where}: no free cell (p < free_thresh {free_t:g}) in {image.name}")
    return OccupancyMap(free, res, (float(origin[0]), float(origin[1])), path.stem)


def free_rectangles(m: OccupancyMap) -> list[tuple[float, float, float, float]]:
    """The free cells as rectangles (xmin, ymin, xmax, ymax): each row's runs, a run joined with
    the same run (same columns) of the rows above."""
    rows, _ = m.free.shape
    open_runs: dict[tuple[int, int], int] = {}  # (c0, c1) -> first row
    rects = []

    def close(run, r0, r1):
        x0, y0 = m.origin[0] + run[0] * m.resolution, m.origin[1] + r0 * m.resolution
        x1, y1 = m.origin[0] + run[1] * m.resolution, m.origin[1] + r1 * m.resolution
        rects.append(tuple(round(float(v), 6) for v in (x0, y0, x1, y1)))

    for r in range(rows + 1):
        runs = set()
        if r < rows:
            row = np.concatenate([[False], m.free[r], [False]])
            edges = np.flatnonzero(row[1:] != row[:-1])
            runs = {(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)}
        for run in list(open_runs):
            if run not in runs:
                close(run, open_runs.pop(run), r)
        for run in runs:
            open_runs.setdefault(run, r)
    return sorted(rects, key=lambda q: (q[1], q[0]))


def free_outline(m: OccupancyMap) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The walls: every cell edge between a free cell and one that is not (or the map's edge),
    runs along a row or column of edges joined into one segment."""
    f = np.pad(m.free, 1, constant_values=False)
    res, (ox, oy) = m.resolution, m.origin
    walls = []
    # horizontal edges: between padded rows i and i+1, i.e. at y = oy + i * res
    h = f[1:, 1:-1] != f[:-1, 1:-1]
    for i in range(h.shape[0]):
        row = np.concatenate([[False], h[i], [False]])
        e = np.flatnonzero(row[1:] != row[:-1])
        y = oy + i * res
        walls += [
            ((ox + a * res, y), (ox + b * res, y)) for a, b in zip(e[::2], e[1::2], strict=True)
        ]
    v = f[1:-1, 1:] != f[1:-1, :-1]
    for j in range(v.shape[1]):
        col = np.concatenate([[False], v[:, j], [False]])
        e = np.flatnonzero(col[1:] != col[:-1])
        x = ox + j * res
        walls += [
            ((x, oy + a * res), (x, oy + b * res)) for a, b in zip(e[::2], e[1::2], strict=True)
        ]
    return [tuple((round(float(px), 6), round(float(py), 6)) for px, py in w) for w in walls]


def _clearance(m: OccupancyMap) -> np.ndarray:
    """Per cell, m from its centre to the nearest cell that is not free (the map's edge counts)."""
    from scipy.ndimage import distance_transform_edt

    padded = np.pad(m.free, 1, constant_values=False)
    return distance_transform_edt(padded)[1:-1, 1:-1] * m.resolution - 0.5 * m.resolution


def _clear_line(m: OccupancyMap, dist: np.ndarray, a, b, clearance: float) -> bool:
    n = max(1, math.ceil(2.0 * math.dist(a, b) / m.resolution))
    for k in range(n + 1):
        r, c = m.cell(a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n)
        if not m.inside(r, c) or dist[r, c] < clearance:
            return False
    return True


def plan(m: OccupancyMap, start, goal, clearance: float) -> list[tuple[float, float]]:
    """The points of a path from start to goal (both included) on cells at least `clearance`
    from any cell that is not free, in the fewest straight legs that keep it."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    dist = _clearance(m)
    ok = dist >= clearance
    for name, p in (("start", start), ("goal", goal)):
        r, c = m.cell(*p)
        if not m.inside(r, c) or not m.free[r, c]:
            raise ScenarioError(f"{m.name}: the {name} ({p[0]:g}, {p[1]:g}) is not on a free cell")
        if not ok[r, c]:
            raise ScenarioError(
                f"{m.name}: the {name} ({p[0]:g}, {p[1]:g}) is {max(dist[r, c], 0):.2f} m from "
                f"the nearest wall or unknown cell; the robot needs {clearance:g} m (--clearance)"
            )
    index = -np.ones(m.free.shape, dtype=np.int64)
    cells = np.argwhere(ok)
    index[ok] = np.arange(len(cells))
    # cost per m: 1 far from walls, up to 2 near them, so paths keep to a corridor's middle
    weight = 2.0 / (1.0 + np.minimum(dist / (2.0 * clearance), 1.0))
    src, dst, cost = [], [], []
    rows, cols = m.free.shape
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = cells
        b = a + (dr, dc)
        keep = (b[:, 0] >= 0) & (b[:, 0] < rows) & (b[:, 1] >= 0) & (b[:, 1] < cols)
        a, b = a[keep], b[keep]
        keep = ok[b[:, 0], b[:, 1]]
        a, b = a[keep], b[keep]
        step = math.hypot(dr, dc) * m.resolution
        src.append(index[a[:, 0], a[:, 1]])
        dst.append(index[b[:, 0], b[:, 1]])
        cost.append(step * 0.5 * (weight[a[:, 0], a[:, 1]] + weight[b[:, 0], b[:, 1]]))
    n = len(cells)
    graph = coo_matrix(
        (np.concatenate(cost), (np.concatenate(src), np.concatenate(dst))), shape=(n, n)
    ).tocsr()
    s, g = index[m.cell(*start)], index[m.cell(*goal)]
    total, pred = dijkstra(graph, directed=False, indices=s, return_predecessors=True)
    if not np.isfinite(total[g]):
        raise ScenarioError(
            f"{m.name}: no path from the start to the goal keeping {clearance:g} m from walls"
        )
    chain = [g]
    while chain[-1] != s:
        chain.append(pred[chain[-1]])
    points = [tuple(start), *(m.centre(*cells[i]) for i in reversed(chain[1:-1])), tuple(goal)]
    out = [points[0]]
    i = 0
    while i < len(points) - 1:  # the farthest point still in a clear straight line
        j = len(points) - 1
        while j > i + 1 and not _clear_line(m, dist, points[i], points[j], clearance):
            j -= 1
        out.append(points[j])
        i = j
    # to the millimetre; the scenario's own check then says if rounding cost the clearance
    return [(round(float(x), 3), round(float(y), 3)) for x, y in out]


def read_path(path: str | Path) -> list[tuple[float, float]]:
    """Path points from a CSV file (x, y per row; a header row is skipped) or a YAML file (a list
    of [x, y], or a nav_msgs/Path as `ros2 topic echo` prints it: poses[].pose.position)."""
    path = Path(path)
    text = read_input(path, "path").decode("utf-8", errors="replace")
    points = []
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise ScenarioError(f"{path}: not YAML ({type(e).__name__})") from None
        if isinstance(doc, dict) and isinstance(doc.get("poses"), list):
            try:
                doc = [
                    [p["pose"]["position"]["x"], p["pose"]["position"]["y"]] for p in doc["poses"]
                ]
            except (TypeError, KeyError):
                raise ScenarioError(f"{path}: poses[] without pose.position.x/y") from None
        if not isinstance(doc, list):
            raise ScenarioError(f"{path}: a path is a list of [x, y] or a nav_msgs/Path's poses")
        rows = doc
    else:
        rows = [r for r in csv.reader(io.StringIO(text)) if r and not r[0].startswith("#")]
        if rows and not _is_number(rows[0][0]):
            rows = rows[1:]  # a header
    for i, row in enumerate(rows):
        try:
            x, y = float(row[0]), float(row[1])
        except (TypeError, ValueError, IndexError, KeyError):
            raise ScenarioError(f"{path}: point {i + 1} is not x, y: {row!r}") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ScenarioError(f"{path}: point {i + 1} is not finite: {row!r}")
        points.append((x, y))
    if len(points) < 2:
        raise ScenarioError(f"{path}: a path needs a start and at least one more point")
    return points


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def scenario_from_map(
    m: OccupancyMap,
    path: list[tuple[float, float]] | None = None,
    start=None,
    goal=None,
    clearance: float = 0.4,
    density: float | None = None,
    name: str | None = None,
) -> Scenario:
    """The scenario of map `m`: driven along `path` (its first point the start) or along a path
    planned from `start` to `goal`. Checked as every scenario is (sim.scenario.check_geometry)."""
    if not (math.isfinite(clearance) and clearance > 0):
        raise ScenarioError(f"{m.name}: clearance must be > 0 m, got {clearance!r}")
    if path is None:
        if start is None or goal is None:
            raise ScenarioError(f"{m.name}: give a path, or a start and a goal to plan between")
        path = plan(m, tuple(start), tuple(goal), clearance)
    s = _along(name or m.name, path, tuple(free_outline(m)), tuple(free_rectangles(m)), density)
    check_geometry(s, f"the world of {m.name}")
    return s


def _along(name: str, path, walls, mapped, density) -> Scenario:
    """The scenario of a map's floor and walls driven along `path` (its first point the start,
    heading for the second), with the timeout of its length."""
    (x0, y0), (x1, y1) = path[0], path[1]
    length = sum(math.dist(a, b) for a, b in zip(path, path[1:], strict=False))
    return Scenario(
        name=name,
        timeout_s=path_timeout(length),
        start=(float(x0), float(y0), math.atan2(y1 - y0, x1 - x0)),
        waypoints=tuple((float(x), float(y)) for x, y in path[1:]),
        walls=tuple(walls),
        mapped=tuple(mapped),
        leaving_map_fails=False,
        landmark_density=density,
    )


def rasterize(s: Scenario, resolution: float, margin: float = 0.5) -> tuple[np.ndarray, dict]:
    """`s` drawn as a map_server map: an 8-bit grey image (254 free: a cell whose centre is on the
    mapped floor; 0 occupied: a cell a wall crosses, or off the floor), and the YAML fields
    (image left for the caller to name)."""
    xs = [v for r in s.mapped for v in (r[0], r[2])] + [p[0] for w in s.walls for p in w]
    ys = [v for r in s.mapped for v in (r[1], r[3])] + [p[1] for w in s.walls for p in w]
    ox, oy = min(xs) - margin, min(ys) - margin
    cols = math.ceil((max(xs) + margin - ox) / resolution)
    rows = math.ceil((max(ys) + margin - oy) / resolution)
    cx = ox + (np.arange(cols) + 0.5) * resolution
    cy = oy + (np.arange(rows) + 0.5) * resolution
    X, Y = np.meshgrid(cx, cy)
    free = np.zeros((rows, cols), dtype=bool)
    for x0, y0, x1, y1 in s.mapped:
        free |= (X >= x0) & (X <= x1) & (Y >= y0) & (Y <= y1)
    for (ax, ay), (bx, by) in s.walls:  # every cell a wall passes through is occupied
        n = max(1, math.ceil(4.0 * math.dist((ax, ay), (bx, by)) / resolution))
        t = np.linspace(0.0, 1.0, n + 1)
        c = np.floor((ax + (bx - ax) * t - ox) / resolution).astype(int)
        r = np.floor((ay + (by - ay) * t - oy) / resolution).astype(int)
        keep = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        free[r[keep], c[keep]] = False
    image = np.where(free, 254, 0).astype(np.uint8)[::-1]
    doc = {
        "resolution": resolution,
        "origin": [float(ox), float(oy), 0.0],
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "negate": 0,
        "mode": "trinary",
    }
    return image, doc


def map_digest(path: str | Path) -> str:
    """SHA-256 of a map: its YAML file's bytes, then its image's."""
    import hashlib

    import yaml

    path = Path(path)
    data = read_input(path, "map", MAX_YAML_BYTES)
    try:
        doc = yaml.safe_load(data.decode("utf-8"))
        image = Path(doc["image"])
    except Exception:  # load_map says what is wrong with it
        load_map(path)
        raise
    image = image if image.is_absolute() else path.parent / image
    return hashlib.sha256(data + b"\0" + read_input(image, "map image")).hexdigest()


_PREPARED: dict[tuple[str, str], tuple] = {}


def _prepared(path: str, digest: str):
    """A map's cells, clearance, floor and walls, read once per process and checked against the
    digest its family recorded."""
    key = (path, digest)
    if key not in _PREPARED:
        if map_digest(path) != digest:
            raise ScenarioError(
                f"{path}: the map changed since its family was read (sha256 {digest[:12]}): "
                "worlds drawn from it now would be others"
            )
        m = load_map(path)
        _PREPARED[key] = (m, _clearance(m), tuple(free_rectangles(m)), tuple(free_outline(m)))
    return _PREPARED[key]


def family_world(family, seed: int) -> Scenario:
    """World `seed` of a map family (sim.generator.MapFamily): a start and a goal drawn on cells
    at least the family's clearance from any cell that is not free, their straight distance in
    its range, the path planned between them (plan), the density drawn from its range. The same
    seed, the same world."""
    m, dist, mapped, walls = _prepared(family.map, family.map_sha256)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x6D6170]))
    density = float(rng.uniform(*family.landmark_density))
    cells = np.argwhere(dist >= family.clearance)
    if len(cells) < 2:
        raise ScenarioError(f"{family.name}: no two cells {family.clearance:g} m from any wall")
    lo, hi = family.distance
    for _ in range(200):
        a, b = cells[rng.integers(len(cells), size=2)]
        pa, pb = m.centre(*a), m.centre(*b)
        if not lo <= math.dist(pa, pb) <= hi:
            continue
        pa, pb = (round(pa[0], 6), round(pa[1], 6)), (round(pb[0], 6), round(pb[1], 6))
        try:
            path = plan(m, pa, pb, family.clearance)
        except ScenarioError:  # another room, no way between them
            continue
        s = _along(f"{family.name}-{seed}", path, walls, mapped, density)
        check_geometry(s, f"world {seed} of {family.name}")
        return s
    raise ScenarioError(
        f"{family.name}: no start and goal {lo:g}..{hi:g} m apart with a path between them in "
        f"200 draws (world {seed}); widen distance or lower clearance"
    )
