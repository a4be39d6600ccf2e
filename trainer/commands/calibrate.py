"""blurnav calibrate: eq. 13 and the camera's noise fitted to a log of its frames
(trainer.calibrate), written as a robot file's sensor section."""

import argparse

from blurnav.trainer.calibrate import TOPIC
from blurnav.trainer.commands._args import HelpFormatter

NAME = "calibrate"


def add_subparser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        NAME,
        help="fit the blur model p(z|v) (eq. 13) and the range/bearing noise to a camera log",
        description="Fit eq. 13 by maximum likelihood to a log of camera frames (CSV: t, speed, "
        "in_view, detected; or a ROS 2 bag of blurnav_msgs/msg/CameraFrame), and the "
        "range/bearing noise to its detections with ground truth, with 95 %% intervals; write "
        "them as a robot file's [blur] and [world] keys.",
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "source",
        metavar="LOG",
        help="frames CSV (t, speed in m/s, in_view, detected per camera frame), or a ROS 2 bag "
        "folder of CameraFrame messages (protocol/ros/CameraFrame.msg)",
    )
    p.add_argument("--topic", default=TOPIC, help="the bag's CameraFrame topic")
    p.add_argument(
        "--detections",
        default=None,
        help="detections CSV: t, range, bearing, true_range, true_bearing per detected landmark "
        "(without it the noise is not fitted and the robot file's values stay)",
    )
    p.add_argument(
        "--base",
        default=None,
        help="robot file (a name in configs/robots/ or a path) whose every other line the "
        "output keeps (default: the output holds only the fitted keys)",
    )
    p.add_argument("--name", default=None, help="the robot's name in a new robot file")
    p.add_argument("--out", default=None, help="robot file to write (TOML)")
    p.add_argument("--report", default=None, help="JSON file for the estimates and intervals")
    return p


def run(args) -> int:
    from blurnav.runtime_py.fileio import write_text_atomic
    from blurnav.trainer.calibrate import calibrate, read_log, robot_toml
    from blurnav.trainer.config import ROBOT_DIR, load_config

    base_text = None
    if args.base is not None:
        from pathlib import Path

        base = Path(args.base)
        if not base.suffix and not base.exists():
            base = ROBOT_DIR / f"{args.base}.toml"
        load_config(robot=base)  # a valid robot file, before the work
        base_text = base.read_text()
    cal = calibrate(read_log(args.source, args.detections, args.topic))
    print(
        f"{cal.source}: {cal.frames} frames, {cal.in_view} landmarks in view, {cal.detected} "
        f"detected, speeds {cal.speeds[0]:.2f}-{cal.speeds[1]:.2f} m/s"
    )
    print(f"{'':12s} {'fitted':>10s}   95 % interval")
    rows = [*cal.blur.items(), ("v50 (m/s)", cal.v50)]
    rows += [(k, e) for k, e in (("range_std", cal.range_std), ("bearing_std", cal.bearing_std))]
    for k, e in rows:
        if e is None:
            print(f"{k:12s} {'-':>10s}   (no --detections: not fitted)")
        else:
            print(f"{k:12s} {e.value:10.5g}   {e.low:.5g} .. {e.high:.5g}")
    if args.report is not None:
        import json

        write_text_atomic(args.report, json.dumps(cal.as_dict(), indent=1) + "\n")
        print(f"wrote {args.report}")
    if args.out is not None:
        text = robot_toml(cal, base_text, args.name)
        write_text_atomic(args.out, text)
        load_config(robot=args.out)  # what every command will read
        print(f"wrote {args.out}: use it with --robot {args.out}")
    return 0
