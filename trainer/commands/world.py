"""blurnav world: a scenario file from a ROS/Nav2 occupancy map (sim.occupancy)."""

import argparse
import math

from blurnav.trainer.commands._args import HelpFormatter

NAME = "world"


def add_subparser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        NAME,
        help="a scenario from an occupancy map (map_server YAML + PGM/PNG) and a path, or a "
        "start and goal to plan between",
        formatter_class=HelpFormatter,
    )
    p.add_argument("--map", required=True, help="map_server YAML file (its image beside it)")
    way = p.add_mutually_exclusive_group(required=True)
    way.add_argument(
        "--path",
        default=None,
        help="waypoints: CSV (x, y per row) or YAML (a list of [x, y], or a nav_msgs/Path's "
        "poses); the first point is the start",
    )
    way.add_argument(
        "--goal",
        nargs=2,
        type=float,
        metavar=("X", "Y"),
        default=None,
        help="plan a path on the grid from --start to this point (m, map frame)",
    )
    p.add_argument(
        "--start", nargs=2, type=float, metavar=("X", "Y"), default=None, help="with --goal"
    )
    p.add_argument(
        "--clearance",
        type=float,
        default=0.4,
        help="m a planned path keeps from walls and unknown cells (the robot's half width and "
        "a margin)",
    )
    p.add_argument(
        "--density",
        type=float,
        default=None,
        help="landmarks per m² of this floor (default: the config's world.landmark_density)",
    )
    p.add_argument(
        "--name",
        default=None,
        help="the scenario's name, as reports show it (default: --out's file name without "
        "its .toml)",
    )
    p.add_argument("--out", required=True, help="scenario TOML to write")
    return p


def run(args) -> int:
    from pathlib import Path

    from blurnav.runtime_py.fileio import write_text_atomic
    from blurnav.sim.generator import scenario_toml
    from blurnav.sim.occupancy import load_map, read_path, scenario_from_map
    from blurnav.sim.scenario import MAX_DENSITY, load_scenario

    if args.goal is not None and args.start is None:
        raise ValueError("--goal plans from --start: give both")
    if args.path is not None and args.start is not None:
        raise ValueError("--start is the path's first point: give --path or --start/--goal")
    if args.density is not None and not (0 < args.density <= MAX_DENSITY):
        raise ValueError(f"--density must be in (0, {MAX_DENSITY:g}] landmarks per m²")
    m = load_map(args.map)
    path = read_path(args.path) if args.path is not None else None
    name = args.name if args.name is not None else Path(args.out).stem
    s = scenario_from_map(m, path, args.start, args.goal, args.clearance, args.density, name)
    write_text_atomic(args.out, scenario_toml(s))
    again = load_scenario(args.out)  # what every command will read
    legs = [s.start[:2], *s.waypoints]
    length = sum(math.dist(a, b) for a, b in zip(legs, legs[1:], strict=False))
    print(
        f"wrote {args.out}: {again.name}, {m.free.shape[1]} x {m.free.shape[0]} cells of "
        f"{m.resolution:g} m, {len(s.mapped)} floor rectangles, {len(s.walls)} walls, "
        f"{len(s.waypoints)} leg{'s' if len(s.waypoints) != 1 else ''}, {length:.2f} m, "
        f"timeout {s.timeout_s:g} s\n"
        f"  try it: blurnav check --scenario {args.out}"
    )
    return 0
