"""blurnav camlog: the log the simulated camera writes while the robot drives at a range of
speeds (trainer.calibrate.simulate_log), in the format `blurnav calibrate` reads."""

import argparse

from blurnav.trainer.argtypes import positive_int, seed_int
from blurnav.trainer.commands._args import HelpFormatter, config_args, config_of

NAME = "camlog"


def _speeds(text: str) -> tuple[float, ...]:
    import math

    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated speeds, got {text!r}") from None
    if not values or not all(math.isfinite(v) and v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected positive speeds (m/s), got {text!r}")
    return values


def add_subparser(sub) -> argparse.ArgumentParser:
    from blurnav.trainer.calibrate import SIM_SPEEDS

    p = sub.add_parser(
        NAME,
        help="write the camera log the simulator's robot records at a range of speeds (to try "
        "or test blurnav calibrate)",
        formatter_class=HelpFormatter,
    )
    p.add_argument("--scenario", default="hallway", help="scenario name or TOML path")
    p.add_argument(
        "--speeds",
        type=_speeds,
        default=SIM_SPEEDS,
        help="target speeds, m/s, one episode each (comma-separated)",
    )
    p.add_argument("--frames", type=positive_int, default=200, help="frames per speed at most")
    p.add_argument("--seed", type=seed_int, default=1, help="speed i drives world seed SEED+i")
    p.add_argument("--out", required=True, help="frames CSV to write, or the bag folder with --bag")
    p.add_argument("--detections-out", default=None, help="detections CSV to write")
    p.add_argument(
        "--bag",
        choices=["sqlite3", "mcap"],
        default=None,
        help="write a ROS 2 bag of CameraFrame messages (this storage) to --out instead",
    )
    config_args(p)
    return p


def run(args) -> int:
    from blurnav.sim.scenario import load_scenario
    from blurnav.trainer.calibrate import simulate_log, write_log

    cfg = config_of(args)
    scenario = load_scenario(args.scenario)
    log = simulate_log(cfg, scenario, args.seed, args.speeds, args.frames)
    if args.bag is not None:
        if args.detections_out is not None:
            raise ValueError("--bag writes the detections into its frames: no --detections-out")
        from blurnav.trainer.calibrate import write_bag

        write_bag(log, args.out, storage=args.bag)
    else:
        write_log(log, args.out, args.detections_out)
    blur = ", ".join(f"{k} = {v:g}" for k, v in vars(cfg.blur).items())
    print(
        f"wrote {args.out}: {len(log.t)} frames, {int(log.in_view.sum())} landmarks in view, "
        f"{int(log.detected.sum())} detected at {min(args.speeds):g}-{max(args.speeds):g} m/s "
        f"(the camera of {cfg.source}: {blur})"
    )
    if args.detections_out:
        print(f"wrote {args.detections_out}: {len(log.detections)} detections with ground truth")
    return 0
