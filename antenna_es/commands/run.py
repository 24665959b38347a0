"""``antenna-es run``: the SIL experiment (node graph, recorded to a bag); logic in :mod:`antenna_es.sil`."""
from __future__ import annotations

import argparse
from pathlib import Path

from antenna_es.commands._common import finite_float, positive_float

EXAMPLES = """examples:
  antenna-es run                                      # paper scenario, posture red, 60 s, lockstep
  antenna-es run --posture blue --duration 30         # another posture of the scenario
  antenna-es run --theta0 0.3 2.0 --out bags/try1     # any initial angles (rad), named bag
  antenna-es run --mode realtime -p plant_simulator.real_time_factor:=2.0
  antenna-es run -p es_controller.k1:=0.4 -p es_controller.epsilon:=0.02
  antenna-es analyze bags/try1                        # then: metrics and figures from the bag
  antenna-es run --duration 20 --no-record            # no bag: the graph's speed without the recorder
  antenna-es run --mode realtime --foxglove           # live in Foxglove: ws://127.0.0.1:8765 (docs/foxglove.md)

Nodes: signal_source, es_controller, plant_simulator (parameters: docs/nodes.md), recorded by
bag_recorder.  Each runs as its own process in a free ROS domain (or $ROS_DOMAIN_ID if set).
"""


def register(sub) -> None:
    p = sub.add_parser('run', help='run a scenario as a SIL node graph and record it to a bag',
                       description='Start signal_source, es_controller and plant_simulator (and bag_recorder) '
                       'as separate processes in an isolated ROS domain with the scenario\'s parameters, run '
                       'for --duration s of simulated time, stop every node with SIGINT, check their exit codes '
                       'and print a summary (final error, convergence time, real-time factor, messages per '
                       'topic).  lockstep: deterministic, as fast as the DDS round trip allows; realtime: '
                       'paced by the wall clock.',
                       epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenario', default='paper', metavar='NAME',
                   help='scenario name (config/scenarios/NAME.yaml) or YAML file (default: paper)')
    g = p.add_mutually_exclusive_group()
    g.add_argument('--posture', metavar='NAME', help="initial posture from the scenario's postures "
                   '(default: its sil.posture, red for paper)')
    g.add_argument('--theta0', nargs=2, type=finite_float, metavar=('TH1', 'TH2'),
                   help='initial joint angles, rad')
    p.add_argument('--duration', type=positive_float, metavar='S',
                   help="simulated seconds (default: the scenario's sil.duration, 60 for paper)")
    from antenna_es.core.baselines import BASELINES
    p.add_argument('--controller', default='es', choices=('es',) + BASELINES,
                   help='the law: es (the paper\'s, power only; default) or a baseline that also reads the '
                   'encoder angles (baseline_controller in the controller\'s slot)')
    p.add_argument('--mode', choices=('lockstep', 'realtime'),
                   help="time mode (default: the scenario's sil.mode, lockstep for paper)")
    p.add_argument('--out', type=Path, metavar='DIR',
                   help='bag directory to create, must not exist (default: bags/<scenario>_<posture>_<time>)')
    p.add_argument('-p', dest='overrides', action='append', default=[], metavar='NODE.PARAM:=VALUE',
                   help='override a node parameter (repeatable), e.g. es_controller.k1:=0.4')
    p.add_argument('--connect-timeout', type=positive_float, default=30.0, metavar='S',
                   help='longest wait for the graph to connect (default 30)')
    p.add_argument('--pin', default='auto', choices=('auto', 'off'),
                   help='CPU affinity of the nodes. auto (default), with 2 or more CPUs: lockstep gives '
                   'plant_simulator and es_controller a CPU each (both poll for the other\'s message), '
                   'the source and the recorder share the plant\'s; realtime gives es_controller a CPU of '
                   'its own and the other nodes the rest; off: leave placement to the OS scheduler')
    p.add_argument('--no-record', dest='record', action='store_false',
                   help='run without bag_recorder: no bag, so no metrics in the summary (e.g. to see '
                   'what recording costs in lockstep speed)')
    p.add_argument('--foxglove', nargs='?', const=8765, type=_port, metavar='PORT',
                   help='also serve the run live on a Foxglove WebSocket server (foxglove_server) on PORT '
                   '(default 8765; 0: any free port, the log says which): topics, pointing error, 3D scene, '
                   'and the controller\'s parameters (docs/foxglove.md)')
    p.add_argument('--foxglove-host', default='127.0.0.1', metavar='HOST',
                   help='address the Foxglove server binds (default 127.0.0.1; 0.0.0.0: every interface, '
                   'no authentication: trusted networks only)')
    p.set_defaults(func=command)


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f'{text!r} is not a TCP port; allowed: an integer in [0, 65535]')
    return port


def command(args: argparse.Namespace) -> int:
    from antenna_es.sil import RunConfig, format_summary, run_sil
    cfg = RunConfig(scenario=args.scenario, posture=args.posture,
                    theta0=tuple(args.theta0) if args.theta0 else None, duration=args.duration,
                    mode=args.mode, out=args.out, overrides=list(args.overrides),
                    connect_timeout=args.connect_timeout, controller=args.controller, pin=args.pin,
                    record=args.record, foxglove=args.foxglove, foxglove_host=args.foxglove_host)
    result = run_sil(cfg)
    print(format_summary(result))
    return 0
