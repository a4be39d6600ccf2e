"""Figures: one episode like the paper's Fig. 6, and sweep bar charts like Fig. 7."""

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

from blurnav.runtime_py.fileio import write_bytes_atomic  # noqa: E402
from blurnav.sim.scenario import Scenario  # noqa: E402
from blurnav.trainer.loop import EpisodeResult  # noqa: E402

__all__ = [
    "animate_episode",
    "plot_bars",
    "plot_clusters",
    "plot_curve",
    "plot_episode",
    "plot_ratio_maps",
]


def _map_legend(fig, ax) -> None:
    """The map's legend in the figure's bottom margin, under the map: on the map it would hide
    the waypoints or the path, whatever the world's shape."""
    fig.subplots_adjust(bottom=0.2)
    box = ax.get_position()
    fig.legend(
        *ax.get_legend_handles_labels(),
        loc="lower center",
        bbox_to_anchor=(box.x0 + box.width / 2, 0.0),
        ncol=4,
        fontsize=7,
        frameon=False,
    )


def _ellipse(x: np.ndarray, P: np.ndarray, n_std: float = 2.0) -> Ellipse:
    vals, vecs = np.linalg.eigh(P[:2, :2])
    vals = np.clip(vals, 0.0, None)
    angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
    w, h = 2 * n_std * np.sqrt(vals[1]), 2 * n_std * np.sqrt(vals[0])
    return Ellipse(x[:2], w, h, angle=angle, fill=False, color="tab:red", lw=0.6)


def plot_episode(res: EpisodeResult, scenario: Scenario, path: str | Path, title: str = "") -> None:
    """Trajectory (true, estimated with 2-sigma ellipses, landmarks) and d, h, v over time."""
    tr = res.trace
    if tr is None:
        raise ValueError("plot_episode needs an episode run with record=True")
    fig = plt.figure(figsize=(13, 5))
    ax = fig.add_subplot(1, 2, 1)
    lm = tr["landmarks"]
    ax.scatter(lm[:, 0], lm[:, 1], s=1, c="0.75", label="landmarks")
    for a, b in scenario.walls:
        ax.plot([a[0], b[0]], [a[1], b[1]], "k-", lw=2)
    ax.plot(tr["true"][:, 0], tr["true"][:, 1], "tab:blue", lw=1.5, label="true")
    ax.plot(tr["est"][:, 0], tr["est"][:, 1], "tab:red", lw=1, ls="--", label="estimate")
    step = max(1, len(tr["t"]) // 40)
    for k in range(0, len(tr["t"]), step):
        ax.add_patch(_ellipse(tr["est"][k], tr["P"][k]))
    pts = np.array([scenario.start[:2], *scenario.waypoints])
    ax.plot(pts[:, 0], pts[:, 1], "g*", ms=12, label="waypoints")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    _map_legend(fig, ax)
    ax.set_title(title or f"{scenario.name}, seed {res.seed}: {res.outcome} in {res.time_s:.1f} s")

    ax1 = fig.add_subplot(1, 2, 2)
    t = tr["t"]
    ax1.plot(t, tr["d"], "tab:green", label="distance d [m]")
    ax1.set_xlabel("time [s]")
    ax1.set_ylabel("d [m], v_target [m/s x 10]")
    ax1.step(t, 10 * tr["v"], "k", where="post", lw=1, label="v_target x 10 [m/s]")
    ax2 = ax1.twinx()
    ax2.plot(t, tr["h"], "tab:purple", label="entropy h")
    ax2.set_ylabel("entropy h [nats]")
    lines = ax1.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax1.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="upper right", fontsize=7)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


ANIMATION_FRAMES = 150
"""At most this many frames in an animation: a long episode is shown at a faster pace."""


def animate_episode(
    res: EpisodeResult,
    scenario: Scenario,
    path: str | Path,
    body: tuple[float, float],
    title: str = "",
    fps: int = 10,
) -> int:
    """An episode as an animated GIF: the robot's body at its true pose and its trail, the
    estimate with its 2-sigma ellipse, the landmarks in view lit as the camera detects them, and
    v_target and h over time with the present marked. `body`: the robot's (length, width), m.
    One frame per tick, or per k ticks when the episode has more than ANIMATION_FRAMES of them;
    returns the number of frames."""
    from matplotlib.patches import Polygon
    from PIL import Image

    tr = res.trace
    if tr is None:
        raise ValueError("animate_episode needs an episode run with record=True")
    n = len(tr["t"])
    step = max(1, -(-n // ANIMATION_FRAMES))
    ticks = list(range(0, n, step))
    if ticks[-1] != n - 1:
        ticks.append(n - 1)
    fig = plt.figure(figsize=(11, 4.6), dpi=72)
    ax = fig.add_subplot(1, 2, 1)
    lm = tr["landmarks"]
    ax.scatter(lm[:, 0], lm[:, 1], s=1, c="0.8")
    for a, b in scenario.walls:
        ax.plot([a[0], b[0]], [a[1], b[1]], "k-", lw=2)
    pts = np.array([scenario.start[:2], *scenario.waypoints])
    ax.plot(pts[:, 0], pts[:, 1], "g*", ms=12, label="waypoints")
    (trail,) = ax.plot([], [], "tab:blue", lw=1.2, label="true")
    (est_trail,) = ax.plot([], [], "tab:red", lw=0.8, ls="--", label="estimate")
    seen = ax.scatter([], [], s=14, c="tab:orange", label="landmarks detected")
    robot = Polygon(np.zeros((4, 2)), closed=True, fc="tab:blue", alpha=0.35, ec="tab:blue")
    ax.add_patch(robot)
    ellipse = _ellipse(tr["est"][0], tr["P"][0])
    ax.add_patch(ellipse)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    _map_legend(fig, ax)
    heading = title or f"{scenario.name}, seed {res.seed}"
    ax.set_title(f"{heading}: {res.outcome} in {res.time_s:.1f} s", fontsize=9)

    ax1 = fig.add_subplot(1, 2, 2)
    t = tr["t"]
    ax1.step(t, tr["v"], "k", where="post", lw=1, label="v_target [m/s]")
    ax1.set_xlabel("time [s]")
    ax1.set_ylabel("v_target [m/s]")
    ax2 = ax1.twinx()
    ax2.plot(t, tr["h"], "tab:purple", lw=1, label="entropy h [nats]")
    ax2.set_ylabel("entropy h [nats]")
    cursor = ax1.axvline(t[0], color="tab:red", lw=1)
    lines = ax1.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax1.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="upper right", fontsize=7)
    fig.tight_layout()
    corners = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * 0.5 * np.asarray(body)

    def draw(k: int):
        x, y, th = tr["true"][k]
        c, s_ = np.cos(th), np.sin(th)
        robot.set_xy(np.column_stack([x + c * corners[:, 0] - s_ * corners[:, 1],
                                      y + s_ * corners[:, 0] + c * corners[:, 1]]))  # fmt: skip
        trail.set_data(tr["true"][: k + 1, 0], tr["true"][: k + 1, 1])
        est_trail.set_data(tr["est"][: k + 1, 0], tr["est"][: k + 1, 1])
        e = _ellipse(tr["est"][k], tr["P"][k])
        ellipse.set_center(e.center)
        ellipse.set_width(e.width)
        ellipse.set_height(e.height)
        ellipse.set_angle(e.angle)
        rows = tr["seen"][k]
        seen.set_offsets(rows[:, :2] if len(rows) else np.empty((0, 2)))
        cursor.set_xdata([t[k], t[k]])
        return robot, trail, est_trail, ellipse, seen, cursor

    # the still parts drawn once; per frame only the moving artists over a copy of them
    moving = draw(0)
    for a in moving:
        a.set_animated(True)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    rgbs = []
    for k in ticks:
        fig.canvas.restore_region(background)
        for a in draw(k):
            a.axes.draw_artist(a)
        rgbs.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    # one palette for every frame, from eight of them: a frame then stores only what changed
    sample = np.concatenate([rgbs[i] for i in np.linspace(0, len(rgbs) - 1, 8).astype(int)])
    palette = Image.fromarray(sample).quantize(colors=64)
    frames = [Image.fromarray(x).quantize(palette=palette, dither=Image.Dither.NONE) for x in rgbs]
    buf = io.BytesIO()
    frames[0].save(
        buf, format="GIF", save_all=True, append_images=frames[1:], duration=1000 // fps, loop=0
    )
    write_bytes_atomic(path, buf.getvalue())
    return len(ticks)


def plot_bars(labels, means, cis, path: str | Path, title: str, xlabel: str) -> None:
    """Mean time to goal with 95 % confidence intervals, one bar per policy (Fig. 7 style)."""
    fig, ax = plt.subplots(figsize=(max(6, 0.6 * len(labels)), 4))
    x = np.arange(len(labels))
    ax.bar(x, means, yerr=cis, capsize=3, color="tab:blue")
    ax.set_xticks(x, labels, rotation=45, ha="right")
    ax.set_ylabel("time to goal [s] (mean, 95 % CI)")
    ax.set_xlabel(xlabel)
    ax.set_title(title)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def plot_curve(curve: dict, path: str | Path, title: str, window: int = 25) -> None:
    """Learning curve: time to goal and return per episode, with a moving average."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for ax, key, label in ((axes[0], "time_s", "time to goal [s]"), (axes[1], "return", "return")):
        y = np.asarray(curve[key], dtype=float)
        ax.plot(y, ".", ms=2, color="0.6")
        if len(y) >= window:
            smooth = np.convolve(y, np.ones(window) / window, mode="valid")
            ax.plot(np.arange(window - 1, len(y)), smooth, "tab:blue", label=f"mean of {window}")
            ax.legend(fontsize=8)
        ax.set_xlabel("learning episode")
        ax.set_ylabel(label)
    fig.suptitle(f"Sarsa(lambda) learning curve: {title}")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def plot_clusters(X: np.ndarray, v: np.ndarray, labels: np.ndarray, doc: dict, path) -> None:
    """Like Fig. 11/12: visited (d, phi, h) colored by v_target, and the clusters found."""
    means = np.asarray(doc["means"]) / np.asarray(doc["scale"]) + np.asarray(doc["offset"])
    fig = plt.figure(figsize=(12, 5))
    for i, (title, c) in enumerate((("v_target [m/s]", v), ("cluster", labels))):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        sc = ax.scatter(X[:, 0], X[:, 1], X[:, 2], c=c, s=3, cmap="viridis" if i == 0 else "tab10")
        if i == 1:
            ax.scatter(means[:, 0], means[:, 1], means[:, 2], c="red", s=80, marker="X")
            for m, vel in zip(means, doc["velocities"], strict=True):
                ax.text(m[0], m[1], m[2], f" {vel:.2f} m/s", fontsize=8)
        else:
            fig.colorbar(sc, ax=ax, shrink=0.6, label=title)
        ax.set_xlabel("d [m]")
        ax.set_ylabel("phi [rad]")
        ax.set_zlabel("h [nats]")
        ax.set_title("visited states by " + title if i == 0 else f"{len(means)} X-means clusters")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def plot_ratio_maps(maps, rows, cols, path, xlabel: str, ylabel: str, title: str) -> None:
    """Side-by-side heat maps of time ratios around 1 (blue: below, red: above). `maps`: a list
    of (panel title, ratio grid [row][col], text grid [row][col])."""
    fig, axes = plt.subplots(1, len(maps), figsize=(5 * len(maps), 3.8), squeeze=False)
    for ax, (panel, grid, text) in zip(axes[0], maps, strict=True):
        im = ax.imshow(
            np.asarray(grid, dtype=float),
            cmap="RdBu_r",
            vmin=0.7,
            vmax=1.3,
            origin="lower",
            aspect="auto",
        )
        for i, row in enumerate(text):
            for j, t in enumerate(row):
                dark = abs(grid[i][j] - 1.0) > 0.18  # white on the deep colours
                ax.text(j, i, t, ha="center", va="center", fontsize=9, color="w" if dark else "k")
        ax.set_xticks(range(len(cols)), cols)
        ax.set_yticks(range(len(rows)), rows)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(panel)
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def _save(fig, path) -> None:
    """savefig through write_bytes_atomic: a PNG that is there whole or not at all, never over a
    device or a folder (the format follows the file name, as savefig's)."""
    buf = io.BytesIO()
    fig.savefig(buf, dpi=110, format=Path(path).suffix.lstrip(".") or "png")
    write_bytes_atomic(path, buf.getvalue())
