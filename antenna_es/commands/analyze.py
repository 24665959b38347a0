"""``antenna-es analyze``: metrics, figures and CSVs from one or more bags."""
from __future__ import annotations

import argparse
from pathlib import Path

from antenna_es.commands._common import finite_float

EXAMPLES = """examples:
  antenna-es analyze bags/run1                        # table + out/analysis/analysis.json + figures
  antenna-es analyze bags/run1 bags/run2 --out cmp    # two runs overlaid in each figure
  antenna-es analyze bags/run1 --csv --out run1       # also run1/<bag>/<topic>.csv
  antenna-es analyze gimbal_bag --power-unit dBm      # a real gimbal's bag: no source direction, so power,
                                                      # loss below the observed peak, torques and rates only
  antenna-es analyze gimbal_bag --peak-dbm -61.5 --source 0.7854 1.5708   # known peak; the source at θd
  antenna-es analyze gimbal_bag --scenario leo_pass   # the source (and pattern) of a scenario
"""


def register(sub) -> None:
    p = sub.add_parser('analyze', help='metrics, figures and CSVs from recorded bags',
                       description='Read rosbag2 bags (recorded by `antenna-es run`, `ros2 bag record` or any '
                       'recorder using the default topics) and print a metrics table: convergence time, final '
                       'and RMS pointing error (and loss in dB for dB patterns), received power and its loss '
                       'below the peak, torque RMS/peak, achieved controller rate and jitter, the receiver\'s '
                       'rate, jitter and sample age, per-topic counts, gaps and missing samples (simulated time '
                       'for lockstep bags, wall time otherwise; the output says which).  Writes DIR/analysis.json '
                       'and PNG figures with all bags overlaid.  A bag without /signal_source/direction and '
                       'without a scenario (a real gimbal) gets every figure that needs no source; --source or '
                       '--scenario name the source for the pointing figures.  What a bag records comes first: '
                       'these options only fill in what it lacks, and the output says which bag used them.  A '
                       'truncated bag is reported with the `antenna-es bag recover` to run.',
                       epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bags', nargs='+', type=Path, metavar='BAG', help='bag directory or .mcap file')
    p.add_argument('--out', type=Path, default=Path('out/analysis'), metavar='DIR',
                   help='output directory (default: out/analysis); never inside a bag')
    p.add_argument('--csv', action='store_true', help='one CSV per topic with flattened fields, in DIR/<bag>/')
    p.add_argument('--no-figures', action='store_true', help='metrics only (no PNGs)')
    p.add_argument('--force', action='store_true', help='overwrite earlier analysis output in DIR')
    src = p.add_argument_group('for bags that do not record it (a real gimbal)')
    src.add_argument('--source', nargs=2, type=finite_float, metavar=('TH1', 'TH2'),
                     help='a static source at joint angles θd = (θ1, θ2), rad: θ1 the zenith angle, θ2 the '
                     'azimuth (the boresight b(θ) = (sinθ1 cosθ2, sinθ1 sinθ2, cosθ1) points at it)')
    src.add_argument('--scenario', metavar='NAME',
                     help='scenario name (config/scenarios) or YAML path: its source motion (time 0 = the '
                     'first joint state), pattern, beamwidth and controller rate')
    src.add_argument('--power-unit', choices=('dBm', 'paper'),
                     help='unit of the recorded power (default: the scenario\'s, else paper units); '
                     'dBm gives the loss below the peak in dB')
    src.add_argument('--peak-dbm', type=finite_float, metavar='DBM',
                     help='the beam peak\'s power, dBm, for the loss below the peak (default: the observed '
                     'maximum, which receiver noise biases high); implies --power-unit dBm')
    p.set_defaults(func=command)


def _given(args: argparse.Namespace):
    from antenna_es.analysis.bag_adapter import Given
    scenario = None
    if args.scenario is not None:
        from antenna_es.core.scenario import load_scenario
        from antenna_es.errors import ConfigError
        try:
            scenario = load_scenario(args.scenario)
        except ConfigError as exc:
            raise ConfigError(f'--scenario: {exc}') from None
    return Given(source_theta=tuple(args.source) if args.source else None, scenario=scenario,
                 scenario_label=args.scenario, power_unit=args.power_unit, peak_dbm=args.peak_dbm)


def command(args: argparse.Namespace) -> int:
    from antenna_es.analysis.report import ANALYSIS_FILE, analyze, format_report
    result = analyze(args.bags, args.out, csv=args.csv, figures=not args.no_figures, force=args.force,
                     given=_given(args))
    print(format_report(result))
    n_fig = len(result.get('figures', []))
    n_csv = sum(len(v) for v in result.get('csv', {}).values())
    extra = ''.join([f', {n_fig} figures' if n_fig else '', f', {n_csv} CSV files' if n_csv else ''])
    print(f'wrote {args.out / ANALYSIS_FILE}{extra}')
    return 0
