"""Floor landmarks: a uniform random field over the mapped area, grid-indexed for view queries."""

import math

import numpy as np

__all__ = ["LandmarkMap", "draw_landmarks"]


MAX_LANDMARKS = 5_000_000
"""More landmarks than this would not fit a simulation's memory and time."""


def draw_landmarks(
    mapped: tuple[tuple[float, float, float, float], ...], density: float, rng: np.random.Generator
) -> np.ndarray:
    """Draw a Poisson field of `density` landmarks per m^2 over the union of `mapped` rectangles.

    Candidates are drawn in the bounding box and those outside every rectangle are dropped, so
    overlapping rectangles are not counted twice. Returns an (N, 2) array of world positions, m.
    """
    rects = np.asarray(mapped, dtype=float)
    x0, y0 = rects[:, 0].min(), rects[:, 1].min()
    x1, y1 = rects[:, 2].max(), rects[:, 3].max()
    expected = density * (x1 - x0) * (y1 - y0)
    if not expected <= MAX_LANDMARKS:
        raise ValueError(
            f"{density:g} landmarks per m^2 over the mapped {x1 - x0:g} x {y1 - y0:g} m would be "
            f"{expected:.3g} landmarks, more than {MAX_LANDMARKS:,}: lower world.landmark_density "
            "or the mapped area"
        )
    n = rng.poisson(expected)
    pts = rng.uniform((x0, y0), (x1, y1), size=(n, 2))
    inside = np.zeros(n, dtype=bool)
    for rx0, ry0, rx1, ry1 in rects:
        inside |= (pts[:, 0] >= rx0) & (pts[:, 0] <= rx1) & (pts[:, 1] >= ry0) & (pts[:, 1] <= ry1)
    return pts[inside]


class LandmarkMap:
    """Landmark positions bucketed into square cells (CSR layout) for fast rectangle queries."""

    def __init__(self, positions: np.ndarray, cell: float = 0.5):
        self.positions = np.asarray(positions, dtype=float).reshape(-1, 2)
        self.cell = cell
        if len(self.positions):
            self.origin = self.positions.min(axis=0) - cell
            extent = self.positions.max(axis=0) + cell - self.origin
        else:
            self.origin = np.zeros(2)
            extent = np.full(2, cell)
        self._ox, self._oy = float(self.origin[0]), float(self.origin[1])
        self.shape = np.maximum(np.ceil(extent / cell).astype(int), 1)
        ij = np.floor((self.positions - self.origin) / cell).astype(int)
        flat = ij[:, 0] * self.shape[1] + ij[:, 1]
        order = np.argsort(flat, kind="stable")
        self._sorted = order
        counts = np.bincount(flat, minlength=int(self.shape[0] * self.shape[1]))
        self._start = np.concatenate(([0], np.cumsum(counts)))

    def __len__(self) -> int:
        return len(self.positions)

    def max_in_box(self, half: float) -> int:
        """The most landmarks `in_box` can return for any box of half side `half`: the fullest
        window of the cells such a box can touch (with a cell to spare for rounding)."""
        if not len(self.positions):
            return 0
        k = math.ceil(2.0 * half / self.cell) + 2
        counts = np.diff(self._start).reshape(int(self.shape[0]), int(self.shape[1]))
        grid = np.pad(counts, ((k, k), (k, k)))
        s = np.zeros((grid.shape[0] + 1, grid.shape[1] + 1), dtype=np.int64)
        s[1:, 1:] = grid.cumsum(axis=0).cumsum(axis=1)
        window = s[k:, k:] - s[:-k, k:] - s[k:, :-k] + s[:-k, :-k]
        return int(window.max())

    def in_box(self, xmin: float, ymin: float, xmax: float, ymax: float) -> np.ndarray:
        """Indices of landmarks in the cells overlapping the axis-aligned box (a superset)."""
        # floats, not arrays: the same operations, once a tick without numpy's call overhead
        ox, oy, cell = self._ox, self._oy, self.cell
        i0, j0 = math.floor((xmin - ox) / cell), math.floor((ymin - oy) / cell)
        i1, j1 = math.floor((xmax - ox) / cell), math.floor((ymax - oy) / cell)
        i0, i1 = max(i0, 0), min(i1, self.shape[0] - 1)
        j0, j1 = max(j0, 0), min(j1, self.shape[1] - 1)
        if i0 > i1 or j0 > j1:
            return np.empty(0, dtype=int)
        parts = []
        for i in range(i0, i1 + 1):
            a = self._start[i * self.shape[1] + j0]
            b = self._start[i * self.shape[1] + j1 + 1]
            parts.append(self._sorted[a:b])
        return np.concatenate(parts)
