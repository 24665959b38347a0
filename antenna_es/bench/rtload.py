"""``bench realtime_load`` (opt-in): the paper scenario in realtime, idle and beside busy processes (issue 15).

``antenna-es run --mode realtime`` of the paper scenario (posture red), 60 s
(quick: 15 s), twice: as the machine is, then with :data:`BUSY` processes
that spin (``python3 -c 'while True: pass'``, normal priority, unpinned) for
the whole run.  Reported for each: the final pointing error (mean of the last
10 s, the run summary's), whether and when the run converged
(``|θ − θd| <= 0.05 rad`` from then on), the controller's late ticks and
missed slots, the plant's late and skipped periods (their diagnostics), the
scheduling each node got, and the machine around it (load average at the
start, the hypervisor's steal on each CPU).  The baseline of the pointing
figures is the headless loop (:func:`antenna_es.core.loop.simulate`) of the
same scenario and duration.

Not part of a plain ``antenna-es bench``: it takes two minutes and loads the
machine.  ``antenna-es bench --only realtime_load``, or
``python -m antenna_es.bench.rtload [SECONDS] [--busy N] [-p NODE.PARAM:=VALUE ...]``
for the figures as JSON.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from antenna_es.bench import BenchError, Row, benchmark, row
from antenna_es.bench._proc import cpu_times, steal_percent

NAME = 'realtime_load'
#: busy processes beside the loaded run, as in issue 15
BUSY = 3
SPIN = 'while True: pass'
TOL_RAD = 0.05


def _int(values: dict[str, str], key: str) -> int:
    try:
        return int(values[key])
    except (KeyError, ValueError):
        raise BenchError(f'the run reported no whole number {key!r} (got {values.get(key)!r})') from None


def measure(duration: float, busy: int = 0, overrides: list[str] | None = None) -> dict[str, Any]:
    """One ``antenna-es run --mode realtime`` of the paper scenario for ``duration`` s with ``busy``
    spinning processes beside it; its figures (s, rad, counts)."""
    from antenna_es.errors import AntennaEsError
    from antenna_es.sil import RunConfig, run_sil
    load = os.getloadavg()[0]
    spinners = [subprocess.Popen([sys.executable, '-c', SPIN]) for _ in range(busy)]
    c0 = [cpu_times({cpu}) for cpu in sorted(os.sched_getaffinity(0))]
    try:
        with tempfile.TemporaryDirectory(prefix='antenna_es_rtload_') as tmp:
            try:
                res = run_sil(RunConfig(scenario='paper', mode='realtime', duration=duration,
                                        out=Path(tmp) / 'bag', overrides=list(overrides or [])), progress=None)
            except AntennaEsError as exc:
                raise BenchError(f'the realtime run with {busy} busy processes failed: {exc}') from exc
    finally:
        for proc in spinners:
            proc.kill()
        for proc in spinners:
            proc.wait()
    steal = [steal_percent(before, cpu_times({cpu}))
             for before, cpu in zip(c0, sorted(os.sched_getaffinity(0)))]
    m = res.metrics or {}
    if 'final_error_norm_rad' not in m:
        raise BenchError(f'the realtime run with {busy} busy processes has no pointing metrics (bag {res.out})')
    ctl, plant = res.controller_final, res.plant_final
    slots = _int(ctl, 'commands_published') + _int(ctl, 'overruns')
    periods = _int(plant, 'samples') + _int(plant, 'periods_skipped')
    return {
        'busy': busy, 'duration_s': duration, 'load_avg_1min': load, 'steal_percent': steal,
        'final_error_rad': float(m['final_error_norm_rad']), 'convergence_time_s': m.get('convergence_time_s'),
        'ticks_late': _int(ctl, 'ticks_late'), 'ticks_missed': _int(ctl, 'overruns'), 'slots': slots,
        'periods_late': _int(plant, 'periods_late'), 'periods_skipped': _int(plant, 'periods_skipped'),
        'schedule_resets': _int(plant, 'schedule_resets'), 'periods': periods,
        'real_time_factor': res.real_time_factor, 'scheduling': dict(res.scheduling),
    }


def reference(duration: float) -> tuple[float, float | None]:
    """The headless loop's final error (rad) and convergence time (s, None: not reached) for the same
    scenario, posture and duration, by the metrics the run summary uses."""
    from antenna_es.analysis.metrics import summarize_result
    from antenna_es.core.loop import simulate
    from antenna_es.core.scenario import load_scenario
    scn = load_scenario('paper')
    m = summarize_result(simulate(scn, theta0=scn.posture('red'), duration=duration), tol=TOL_RAD)[0]
    return float(m['final_error_norm_rad']), m['convergence_time_s']


def _rows(label: str, f: dict[str, Any], ref: tuple[float, float | None]) -> list[Row]:
    conv = f['convergence_time_s']
    share_t = 100.0 * (f['ticks_late'] + f['ticks_missed']) / max(f['slots'], 1)
    share_p = 100.0 * (f['periods_late'] + f['periods_skipped']) / max(f['periods'], 1)
    steal = ', '.join('-' if s is None else f'{s:.1f} %' for s in f['steal_percent'])
    sched = ', '.join(f'{n} {v}' for n, v in f['scheduling'].items())
    name = f'{NAME}, {label}'
    return [
        row(name, f'final error |θ − θd| (mean of the last 10 s); load average {f["load_avg_1min"]:.2f} at the '
            f'start, host steal per CPU {steal}', f['final_error_rad'], 'rad', ref[0], 'headless loop, same run',
            f'<= {TOL_RAD:g} rad', f['final_error_rad'] <= TOL_RAD),
        row(name, f'converged (|θ − θd| <= {TOL_RAD:g} rad from then on): time, or the duration when not reached',
            conv if conv is not None else f['duration_s'], 's', ref[1], 'headless loop', 'converged',
            conv is not None),
        row(name, f'controller ticks late (> half a period) or missed: {f["ticks_late"]} late, {f["ticks_missed"]} '
            f'missed of {f["slots"]} slots', share_t, '%', None, '', '<= 1 % (the WARN share)', share_t <= 1.0),
        row(name, f'plant periods late or skipped: {f["periods_late"]} late, {f["periods_skipped"]} skipped '
            f'({f["schedule_resets"]} schedule resets) of {f["periods"]}; scheduling: {sched}', share_p, '%', None,
            '', '<= 1 % (the WARN share)', share_p <= 1.0),
    ]


@benchmark(NAME, opt_in=True)
def bench_realtime_load(quick: bool) -> list[Row]:
    """The paper scenario in realtime, idle and with three busy processes: pointing error, late ticks."""
    duration = 15.0 if quick else 60.0
    ref = reference(duration)
    idle = measure(duration)
    time.sleep(2.0)                        # the idle run's processes gone before the spinners start
    loaded = measure(duration, BUSY)
    return _rows('idle', idle, ref) + _rows(f'{BUSY} busy processes', loaded, ref)


if __name__ == '__main__':
    import json
    args = sys.argv[1:]
    busy = int(args[args.index('--busy') + 1]) if '--busy' in args else 0
    overrides = [args[i + 1] for i, a in enumerate(args) if a == '-p']
    seconds = float(args[0]) if args and not args[0].startswith('-') else 60.0
    print(json.dumps(measure(seconds, busy, overrides), indent=1))
