"""``antenna-es bag ...``: inspect and repair rosbag2 (MCAP) bags.

``bag info BAG`` prints what ``ros2 bag info`` prints (files, size, duration,
topics with types and counts, custom_data); ``bag recover DIR`` rebuilds a
bag whose recording was cut short (the original file is kept aside).
"""
from __future__ import annotations

import argparse
import datetime as _dt
from pathlib import Path

EXAMPLES = """examples:
  antenna-es bag info bags/run1                 # topics, counts, duration, custom_data
  antenna-es bag info bags/run1/run1_0.mcap
  antenna-es bag recover bags/run1              # after a crash: keep every complete chunk
"""


def register(sub) -> None:
    p = sub.add_parser('bag', help='inspect (info) and repair (recover) recorded bags',
                       description='Inspect and repair rosbag2 bags (MCAP storage).',
                       epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    bag_sub = p.add_subparsers(dest='bag_command', metavar='SUBCOMMAND', parser_class=type(p))
    info = bag_sub.add_parser('info', help='what a bag holds', description='Print the files, duration, '
                              'topics (type, message count) and custom_data of a bag.')
    info.add_argument('bag', type=Path, metavar='BAG', help='bag directory or .mcap file')
    info.set_defaults(func=info_command)
    rec = bag_sub.add_parser('recover', help='rebuild a truncated bag',
                             description='Rebuild a bag whose MCAP file was cut short (recorder killed, '
                             'disk full): every complete chunk is kept, the summary and metadata.yaml '
                             'are rebuilt, the original file is moved aside to *.mcap.truncated.')
    rec.add_argument('dir', type=Path, metavar='DIR', help='bag directory (or one .mcap file in it)')
    rec.set_defaults(func=recover_command)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _size(n: int) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if n < 1024 or unit == 'GiB':
            return f'{n:.1f} {unit}' if unit != 'B' else f'{n} B'
        n /= 1024
    return f'{n} B'


def _stamp(ns: int) -> str:
    when = _dt.datetime.fromtimestamp(ns / 1e9, tz=_dt.timezone.utc)
    return f'{when:%Y-%m-%d %H:%M:%S.%f} UTC ({ns / 1e9:.9f})'


def info_command(args: argparse.Namespace) -> int:
    from antenna_es.bag.reader import BagReader
    with BagReader(args.bag) as bag:
        size = sum(f.stat().st_size for f in bag.files)
        print(f'Files:             {", ".join(str(f) for f in bag.files)}')
        print(f'Bag size:          {_size(size)}')
        print('Storage id:        mcap')
        print(f'ROS Distro:        {bag.ros_distro or "unknown"}')
        print(f'Duration:          {bag.duration / 1e9:.9f}s')
        if bag.message_count:
            print(f'Start:             {_stamp(bag.start_time)}')
            print(f'End:               {_stamp(bag.end_time)}')
        print(f'Messages:          {bag.message_count}')
        topics = bag.topics
        print(f'Topic information: {"" if topics else "none"}')
        for info in topics.values():
            print(f'  Topic: {info.name} | Type: {info.msgtype} | Count: {info.message_count} | '
                  'Serialization Format: cdr')
        custom = bag.custom_data
        if custom:
            print('Custom data:')
            for key, value in custom.items():
                print(f'  {key}: {value}')
    return 0


def recover_command(args: argparse.Namespace) -> int:
    from antenna_es.bag.recover import recover
    report = recover(args.dir)
    for line in report.lines():
        print(line)
    return 0
