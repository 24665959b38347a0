"""``antenna-es tune``: ε, k1, k2 (and p0) from a scenario, predicted, checked and written (core.tuning)."""
from __future__ import annotations

import argparse
import math
import shlex
import sys
import textwrap
from pathlib import Path

import yaml

from antenna_es.commands._common import positive_float
from antenna_es.errors import ConfigError

EXAMPLES = """examples:
  antenna-es tune --scenario ku_1m2                       # tune, predict and check; writes nothing
  antenna-es tune --scenario depoint --set receiver.rate_hz=100 --set receiver.latency_s=0.03 \\
                  --set receiver.time_constant_s=0.01 --max-converge 20 --out my_ku.yaml
  antenna-es tune --scenario my_gimbal.yaml --max-torque 2 --max-torque-rate 20 \\
                  --params-out gimbal_es.yaml          # then: ros2 run ... --params-file gimbal_es.yaml
  antenna-es simulate --scenario my_ku.yaml               # the written scenario runs as any other

Limits: convergence time (--max-converge), steady loss (--max-loss, dB patterns) or error
(--max-error, the paper's pattern), torque and torque rate (--max-torque, --max-torque-rate,
the drive's), latency margin (--latency-margin).  When no tuning meets them, tune says which
limits the closest one misses and why, writes nothing and exits with code 2.
Method and figures: docs/scenarios.md, "Tuning with antenna-es tune".
"""


def _pair(text_values: list[float] | None, name: str) -> tuple[float, float] | None:
    if text_values is None:
        return None
    if len(text_values) not in (1, 2):
        raise ConfigError(f'{name} takes one value (both joints) or two (tilt, azimuth), got {len(text_values)}')
    return (text_values[0], text_values[-1])


class _Dumper(yaml.SafeDumper):
    """Lists of numbers in flow style ([0.96, 2.8]), as the shipped scenarios write them."""


_Dumper.add_representer(list, lambda d, data: d.represent_sequence(
    'tag:yaml.org,2002:seq', data, flow_style=all(not isinstance(v, (list, dict)) for v in data)))


def _dump(data) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, allow_unicode=True)


def register(sub) -> None:
    p = sub.add_parser('tune', help='choose ε, k1, k2 (and p0) for a scenario, predict and check them',
                       description='Choose the ES law (ε, k1, k2 and, where the scenario\'s p0 leaves too little '
                       'margin, p0) from a scenario\'s gimbal (inertia, damping, torque limit), pattern (dish '
                       'and frequency: beamwidth) and receiver (rate, latency, filter).  Prints the predicted '
                       'convergence time, steady pointing error and loss, torque RMS and peak and the latency '
                       'margin, checks them by simulating a batch of postures in closed loop, and writes a '
                       'scenario (--out) and an es_controller parameter file (--params-out).',
                       epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenario', default='paper', help='scenario name (config/scenarios) or YAML path '
                   '(default: paper)')
    p.add_argument('--set', action='append', default=[], metavar='SECTION.KEY=VALUE',
                   help='override a scenario value before tuning, e.g. receiver.latency_s=0.03 (repeatable)')
    p.add_argument('--max-converge', type=positive_float, default=30.0, metavar='S',
                   help='longest convergence (re-peak) time from any check posture, s (default 30)')
    p.add_argument('--max-loss', type=positive_float, default=0.1, metavar='DB',
                   help='dB patterns: largest steady RMS pointing loss, dB (default 0.1)')
    p.add_argument('--max-error', type=positive_float, default=0.05, metavar='RAD',
                   help="the paper's pattern: largest steady RMS error |θ − θ*|, rad (default 0.05)")
    p.add_argument('--band-db', type=positive_float, default=0.1, metavar='DB',
                   help='dB patterns: converged once the loss stays below this, dB (default 0.1)')
    p.add_argument('--tol', type=positive_float, default=0.05, metavar='RAD',
                   help="the paper's pattern: converged once |θ − θ*| stays below this, rad (default 0.05)")
    p.add_argument('--max-torque', type=positive_float, nargs='+', metavar='NM',
                   help="the drive's torque limit per joint, N·m (one value or tilt, azimuth; default: the "
                   "scenario's controller.max_torque); written to both files")
    p.add_argument('--max-torque-rate', type=positive_float, nargs='+', metavar='NM_S',
                   help="the drive's torque slew limit per joint, N·m/s (default: none); written to "
                   '--params-out as max_torque_rate')
    p.add_argument('--latency-margin', type=positive_float, default=2.0, metavar='X',
                   help='required ratio of the delay limit to the receiver\'s effective delay (default 2)')
    p.add_argument('--depoint-db', type=positive_float, default=2.0, metavar='DB',
                   help='dB patterns: the loss of the check ring\'s depoints (±θ1, ±θ2), dB (default 2)')
    p.add_argument('--check-duration', type=positive_float, metavar='S',
                   help='simulated time of the closed-loop check (default: the convergence limit, or 1.3 × the '
                   'predicted time, + 10 s)')
    p.add_argument('--out', type=Path, metavar='FILE.yaml', help='write the tuned scenario here')
    p.add_argument('--params-out', type=Path, metavar='FILE.yaml',
                   help='write es_controller parameters (ros__parameters) here')
    p.add_argument('--quiet', action='store_true', help='no progress lines on stderr')
    p.set_defaults(func=command)


def _yaml_path(path: Path | None, option: str) -> None:
    if path is not None and path.suffix not in ('.yaml', '.yml'):
        raise ConfigError(f'{option} {path} must end in .yaml or .yml')
    if path is not None and path.is_dir():
        raise ConfigError(f'{option} {path} is a directory; give a file name')


def _command_line(args: argparse.Namespace) -> str:
    """The tune command that reproduces this run (options that differ from the defaults)."""
    parts = ['antenna-es', 'tune', '--scenario', args.scenario]
    for item in args.set:
        parts += ['--set', item]
    for opt, default in (('max_converge', 30.0), ('max_loss', 0.1), ('max_error', 0.05), ('band_db', 0.1),
                         ('tol', 0.05), ('latency_margin', 2.0), ('depoint_db', 2.0), ('check_duration', None)):
        value = getattr(args, opt)
        if value != default:
            parts += [f'--{opt.replace("_", "-")}', f'{value:g}']
    for opt in ('max_torque', 'max_torque_rate'):
        if getattr(args, opt):
            parts += [f'--{opt.replace("_", "-")}', *(f'{v:g}' for v in getattr(args, opt))]
    return shlex.join(parts)


def command(args: argparse.Namespace) -> int:
    from antenna_es.commands.simulate import parse_overrides
    from antenna_es.core import tuning
    from antenna_es.core.scenario import scenario_data, scenario_from_dict
    from antenna_es.sil.params import law_parameters

    _yaml_path(args.out, '--out')
    _yaml_path(args.params_out, '--params-out')
    max_torque = _pair(args.max_torque, '--max-torque')
    max_rate = _pair(args.max_torque_rate, '--max-torque-rate')
    data, path = scenario_data(args.scenario, parse_overrides(args.set))
    if max_torque is not None:
        data['controller'] = {**(data.get('controller') or {}), 'max_torque': list(max_torque)}
    if args.out is not None and 'name' not in {s.partition('=')[0].strip() for s in args.set}:
        data['name'] = args.out.stem
    scn = scenario_from_dict(data, str(path))
    limits = tuning.Limits(converge_s=args.max_converge, loss_db=args.max_loss, error_rad=args.max_error,
                           band_db=args.band_db, band_rad=args.tol,
                           max_torque=tuple(scn.es.max_torque),
                           max_torque_rate=max_rate or (math.inf, math.inf),
                           latency_margin=args.latency_margin, depoint_db=args.depoint_db)
    say = None if args.quiet else (lambda text: print(f'  {text}', file=sys.stderr, flush=True))
    if say:
        say(f'tuning scenario {scn.name!r} ({path})')
    res = tuning.tune(scn, limits, check_duration=args.check_duration, progress=say)
    print('\n'.join(tuning.report_lines(res)))
    if not res.ok:
        print('no tuning meets the limits:')
        for reason in res.reasons:
            print(f'  - {reason}')
        if args.out or args.params_out:
            print('nothing written')
        return 2
    command_line = _command_line(args)
    header = [*textwrap.wrap(f'Tuned by `{command_line}`', 100, subsequent_indent='    ', break_long_words=False,
                             break_on_hyphens=False),
              '(docs/scenarios.md, "Tuning with antenna-es tune"):', *tuning.summary_lines(res)]
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        text = _dump(tuning.scenario_mapping(data, res))
        args.out.write_text(''.join(f'# {line}\n' for line in header) + text)
        scenario_from_dict(yaml.safe_load(args.out.read_text()), str(args.out))     # it loads as written
        print(f'wrote {args.out}')
    if args.params_out is not None:
        params = law_parameters(res.scenario)
        params['power_units'] = 'dB' if res.op.db else 'linear'
        params['max_torque_rate'] = [float(v) for v in limits.max_torque_rate]
        params['max_delay_over_epsilon'] = tuning.controller_delay_limit(res)   # (the controller's own check)
        for name in ('max_torque', 'max_torque_rate'):      # no limit: leave another file's limit alone
            if not any(math.isfinite(v) for v in params[name]):
                del params[name]
        args.params_out.parent.mkdir(parents=True, exist_ok=True)
        usage = [f'es_controller parameters for scenario {res.scenario.name!r}.',
                 f'ros2 run antenna_es es_controller --ros-args --params-file {args.params_out}',
                 '(with the plant simulator: -p use_sim_time:=true; on hardware see docs/gimbal.md)']
        text = _dump({'es_controller': {'ros__parameters': params}})
        args.params_out.write_text(''.join(f'# {line}\n' for line in usage + header) + text)
        print(f'wrote {args.params_out}')
    return 0
