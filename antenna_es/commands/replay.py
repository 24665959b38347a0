"""``antenna-es replay``: republish a bag with its original timing (the bag_player node, in-process)."""
from __future__ import annotations

import argparse
from pathlib import Path

from antenna_es.commands._common import finite_float, positive_float

EXAMPLES = """examples:
  antenna-es replay bags/run1                                # everything, recorded timing
  antenna-es replay bags/run1 --rate 2 --topics /received_power   # power only, twice as fast
  antenna-es replay bags/run1 --clock --start 10 --duration 5     # 5 s from t = 10 s, with /clock
The node behind it is `bag_player` (ros2 run antenna_es bag_player --ros-args -p bag:=...).
"""


def non_negative_float(text: str) -> float:
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f'{text!r} must be >= 0')
    return value


def register(sub) -> None:
    p = sub.add_parser('replay', help='republish a recorded bag (original timing scaled by --rate)',
                       description='Republish the recorded messages of BAG as they were recorded (CDR bytes, '
                       'recorded QoS), with the original inter-message timing divided by --rate.  Exits 0 at '
                       'the end of the bag (or on Ctrl-C).  Runs the bag_player node in this process, in the '
                       'ROS domain of the environment (ROS_DOMAIN_ID).',
                       epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bag', type=Path, metavar='BAG', help='bag directory or .mcap file')
    p.add_argument('--rate', type=positive_float, default=1.0, metavar='R', help='speed factor (default 1)')
    p.add_argument('--topics', nargs='+', default=[], metavar='T', help='only these topics (default: all)')
    p.add_argument('--loop', action='store_true', help='start again at the end (until Ctrl-C)')
    p.add_argument('--clock', action='store_true', help='publish /clock from the bag time')
    p.add_argument('--clock-frequency', type=positive_float, default=100.0, metavar='HZ',
                   help='/clock messages per s of wall time (default 100)')
    p.add_argument('--start', type=non_negative_float, default=0.0, metavar='S',
                   help='skip the first S s of the bag')
    p.add_argument('--duration', type=non_negative_float, default=0.0, metavar='D',
                   help='play D s of bag time (default: to the end)')
    p.add_argument('--wait-for-subscribers', type=non_negative_float, default=0.0, metavar='S',
                   help='wait up to S s for a subscriber on every topic before playing')
    p.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    # Bad bag, topic or value: play() prints one error line and returns 2.
    from rclpy.parameter import Parameter

    from antenna_es.nodes.bag_player import play
    overrides = [
        Parameter('bag', value=str(args.bag)),
        Parameter('rate', value=float(args.rate)),
        Parameter('loop', value=bool(args.loop)),
        Parameter('clock', value=bool(args.clock)),
        Parameter('clock_frequency', value=float(args.clock_frequency)),
        Parameter('start', value=float(args.start)),
        Parameter('duration', value=float(args.duration)),
        Parameter('wait_for_subscribers', value=float(args.wait_for_subscribers)),
    ]
    if args.topics:
        overrides.append(Parameter('topics', value=list(args.topics)))
    return play(parameter_overrides=overrides, args=[])
