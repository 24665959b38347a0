"""``bench realtime``: the controller's real-time behaviour in the realtime SIL graph (issue 5).

plant_simulator (``mode:=realtime``, wall-clock paced, 500 Hz samples) +
signal_source + es_controller (``trigger:=timer``, 500 Hz, system clock as on
hardware) + bag_recorder, for 60 s (quick: 10 s).  From the bag:

* achieved mean controller rate: ``(N−1)/span`` of the command publish times
  (the sender's source timestamps the recorder stores), goal within 1 % of
  ``rate_hz``;
* p99 period error ``|period − 1/rate_hz|`` of the same stamps, goal < 1 ms;
* power-sample-to-command latency: each command paired with the latest power
  sample published before it (both publish stamps, one system clock), p50/p99.
  With an unsynchronised fixed-rate timer this is up to one period by design.

The controller's own figures (timer ticks, receive-to-publish age of the sample
each command used) come from the last ``/diagnostics`` status it publishes on
exit (:func:`final_status`, read from the same bag) and are reported beside them.
The first and last second are left out (start-up, shutdown).

Baseline of the period error: a **paced witness** on the controller's CPU
during the run.  A bare Python loop (no ROS, no work) is paced the way
es_controller's loop is: it sleeps until ``TICK_SPIN`` before each 2 ms tick,
spins to it, and drops the slots a late tick overran.  It runs half a period
out of phase, so the two never spin at once.  The lateness it sees is what
waking a sleeping vCPU costs at that moment (on a VM, mostly the
hypervisor's steal), with nothing of the controller in it.  When both miss 1 ms, the host
is the limit, not the controller.  The per-CPU steal during the run is
reported beside it.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from antenna_es.bench import BenchError, Row, benchmark, row
from antenna_es.bench._proc import cpu_times, steal_percent

RATE_HZ = 500.0
TRIM_S = 1.0
DISCOVERY_S = 2.0          # run this much longer: discovery before the first sample
CMD = '/effort_controller/commands'
POWER = '/received_power'
DIAGNOSTICS = '/diagnostics'
#: The whole-run figures (s, Hz, counts) of es_controller's last status, published on exit.
FINAL_KEYS = ('achieved_rate_hz', 'period_jitter_mean_s', 'period_jitter_p99_s', 'latency_p50_s', 'latency_p99_s',
              'overruns', 'commands_published')
#: Timing is measured, not convergence: on a loaded host the paper's full-gain loop can diverge and end
#: the run (docs/gimbal.md); saturated, it stays bounded and every node does the same work per period.
BOUNDED = ['-p', 'max_torque:=[1.0, 1.0]']


def add_realtime_graph(g, bag: Path, rate_hz: float = RATE_HZ, extra: list[str] | None = None,
                       pin: str = 'auto') -> dict:
    """Add the realtime benchmark graph to ``g`` (recorder to ``bag``, source, timer controller,
    realtime plant); ``extra`` are more ``-p`` arguments for es_controller; ``pin`` the CPU
    placement of ``antenna-es run --mode realtime`` (:func:`antenna_es.sil.cpu_layout`).
    Returns ``g.nodes``."""
    from antenna_es.sil import REALTIME_BUSY_WAIT, cpu_layout
    cpus = cpu_layout('realtime', pin)
    poll = ['-p', f'busy_wait:={REALTIME_BUSY_WAIT}'] if cpus else []     # as antenna-es run --mode realtime
    g.add('bag_recorder', ['-p', f'output:={bag}', '-p', f'topics:=[{CMD}, {POWER}, /joint_states, {DIAGNOSTICS}]'],
          cpus=cpus.get('bag_recorder'))
    g.add('signal_source', [], cpus=cpus.get('signal_source'))
    g.add('es_controller', ['-p', 'trigger:=timer', '-p', f'rate_hz:={rate_hz}',
                            '-p', 'use_sim_time:=false'] + BOUNDED + poll + list(extra or []),
          cpus=cpus.get('es_controller'))
    g.add('plant_simulator', ['-p', 'mode:=realtime', '-p', f'sample_rate_hz:={rate_hz}',
                              '-p', f'physics_rate_hz:={2 * rate_hz}'], cpus=cpus.get('plant_simulator'))
    return g.nodes


def measure(duration: float, rate_hz: float = RATE_HZ, extra: list[str] | None = None,
            pin: str = 'auto', witness: bool = False) -> dict[str, float]:
    """Run the realtime graph for ``duration`` s; the figures (s, Hz) from its bag (``ctl_*``: the
    controller's own, from its last /diagnostics status, :func:`final_status`).

    ``witness``: also run :func:`paced_ticks` on the controller's CPUs meanwhile (``witness_*`` figures).
    """
    from antenna_es.analysis.metrics import rate_stats
    from antenna_es.bag import BagReader
    from antenna_es.launch import Graph, wait_for
    from antenna_es.sil import cpu_layout
    with tempfile.TemporaryDirectory(prefix='antenna_es_rt_') as tmp, Graph() as g:
        out = Path(tmp) / 'bag'
        ctl = add_realtime_graph(g, out, rate_hz, extra, pin)['es_controller']
        g.start()
        wait_for(lambda: 'ES law on' in ctl.output(), 30.0, 'es_controller up', processes=list(g.nodes.values()))
        span = duration + 2 * TRIM_S + DISCOVERY_S
        end = time.monotonic() + span
        ticks = Path(tmp) / 'witness.npy'
        wit = _start_witness(span, ticks, cpu_layout('realtime', pin).get('es_controller')) if witness else None
        while time.monotonic() < end:
            g.check_alive()
            time.sleep(0.2)                   # the graph runs on its own; this only paces the check
        if wit is not None and wit.wait(timeout=30.0) != 0:
            raise BenchError(f'the paced witness exited with {wit.returncode}')
        codes = g.stop()
        if any(codes.values()):
            raise BenchError(f'realtime graph exit codes {codes}')
        with BagReader(out) as bag:
            series = bag.read_many([CMD, POWER])
            final = final_status(bag)
        wit_t = np.load(ticks) if wit is not None else None
    cmd_t = series[CMD]['publish_time'].astype(np.float64) * 1e-9
    pow_t = np.sort(series[POWER]['publish_time'].astype(np.float64) * 1e-9)
    if pow_t.size < 10 or cmd_t.size < 10:
        raise BenchError(f'too few messages recorded ({cmd_t.size} commands, {pow_t.size} power samples)')
    cmd_t = np.sort(cmd_t)
    keep = (cmd_t > max(cmd_t[0], pow_t[0]) + TRIM_S) & (cmd_t < cmd_t[-1] - TRIM_S)
    cmd_t = cmd_t[keep]
    stats = rate_stats(cmd_t, rate_hz)
    idx = np.searchsorted(pow_t, cmd_t, side='right') - 1
    ok = idx >= 0
    lat = cmd_t[ok] - pow_t[idx[ok]]
    fig = {'duration_s': stats['duration'], 'commands': float(cmd_t.size), 'rate_hz': stats['mean_rate_hz'],
           'period_p99_error_s': stats['period_p99_error'], 'gaps': float(stats['gaps']),
           'latency_p50_s': float(np.percentile(lat, 50)), 'latency_p99_s': float(np.percentile(lat, 99))}
    if wit_t is not None:
        wit_t = wit_t[(wit_t > wit_t[0] + DISCOVERY_S + TRIM_S) & (wit_t < wit_t[-1] - TRIM_S)]
        w = rate_stats(wit_t, rate_hz)
        fig.update({'witness_p99_error_s': w['period_p99_error'], 'witness_rate_hz': w['mean_rate_hz']})
    fig.update({'ctl_rate_hz': final['achieved_rate_hz'], 'ctl_jitter_mean_s': final['period_jitter_mean_s'],
                'ctl_jitter_p99_s': final['period_jitter_p99_s'], 'ctl_latency_p50_s': final['latency_p50_s'],
                'ctl_latency_p99_s': final['latency_p99_s'], 'ctl_overruns': final['overruns'],
                'ctl_commands': final['commands_published']})
    return fig


def final_status(bag, hardware_id: str = '/es_controller') -> dict[str, float]:
    """:data:`FINAL_KEYS` of the last status of ``hardware_id`` whose message starts with 'stopped' on
    the open bag's /diagnostics (the whole-run figures a node publishes on exit).

    Raises :class:`~antenna_es.bench.BenchError` naming the bag and what is missing: no /diagnostics,
    no such status, a key missing or not a number.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message
    if DIAGNOSTICS not in bag.topics:
        raise BenchError(f'{bag.path}: no {DIAGNOSTICS} recorded, so no final status of {hardware_id}')
    last = None
    for msg in bag.messages([DIAGNOSTICS]):
        for status in deserialize_message(msg.data, DiagnosticArray).status:
            if status.hardware_id == hardware_id and status.message.startswith('stopped'):
                last = status
    if last is None:
        raise BenchError(f"{bag.path}: {DIAGNOSTICS} holds no status of {hardware_id} starting with 'stopped' "
                           f'(the whole-run figures it publishes on exit)')
    values = {kv.key: kv.value for kv in last.values}
    missing = [k for k in FINAL_KEYS if k not in values]
    if missing:
        raise BenchError(f"{bag.path}: {hardware_id}'s final status lacks {', '.join(missing)}")
    out = {}
    for key in FINAL_KEYS:
        try:
            out[key] = float(values[key])
        except ValueError:
            raise BenchError(f"{bag.path}: {hardware_id}'s final status has {key} = {values[key]!r}, "
                               f'not a number') from None
    return out


def paced_ticks(seconds: float, spin: float, period: float = 1.0 / RATE_HZ, offset: float = 0.5) -> np.ndarray:
    """Tick times (``time.perf_counter``, s) of a loop paced as es_controller's (``pacing:=loop``)
    for ``seconds``, doing nothing else: sleep until ``spin`` before each tick, spin to it; the
    slots a late tick overran are dropped (:func:`antenna_es.core.pacing.next_slot`).  The first tick is
    ``offset`` periods out."""
    from antenna_es.core.pacing import next_slot
    clock = time.perf_counter
    ticks = []
    nxt = clock() + (1.0 + offset) * period
    end = nxt + (round(seconds / period) - 0.5) * period       # round(seconds / period) slots
    while nxt < end:
        wait = nxt - spin - clock()
        if wait > 0.0:
            time.sleep(wait)
            continue
        while clock() < nxt:
            pass
        ticks.append(clock())
        nxt = next_slot(nxt, clock(), period)[0]
    return np.array(ticks)


def _start_witness(seconds: float, out: Path, cpus: set[int] | None) -> subprocess.Popen:
    """:func:`paced_ticks` with es_controller's ``TICK_SPIN``, in a process of its own on ``cpus`` (the
    controller's), saved to ``out``."""
    from antenna_es.nodes.es_controller import TICK_SPIN as spin
    code = (f'import os, numpy; from antenna_es.bench.realtime import paced_ticks\n'
            f'{"" if not cpus else f"os.sched_setaffinity(0, {set(cpus)!r})"}\n'
            f'numpy.save({str(out)!r}, paced_ticks({seconds!r}, {spin!r}))')
    return subprocess.Popen([sys.executable, '-c', code])


@benchmark('realtime')
def bench_realtime(quick: bool) -> list[Row]:
    """The timer controller's rate, period error and latency in the realtime graph, beside a paced witness."""
    from antenna_es.sil import cpu_layout
    duration = 10.0 if quick else 60.0
    cpus = cpu_layout('realtime', 'auto').get('es_controller')
    t0 = cpu_times(cpus)
    f = measure(duration, witness=True)
    steal = steal_percent(t0, cpu_times(cpus))
    name = 'realtime controller'
    where = f'{f["duration_s"]:.0f} s, realtime graph + recorder, command publish stamps'
    rate_err = abs(f['rate_hz'] - RATE_HZ) / RATE_HZ
    on = f'CPU {",".join(map(str, sorted(cpus)))}' if cpus else 'any CPU'
    whose = f"the controller's {on}" if cpus else 'all CPUs'
    p99, floor = f['period_p99_error_s'], f['witness_p99_error_s']
    verdict = ('; it missed 1 ms too, so the host is the limit here, not the controller'
               if p99 >= 1e-3 and floor >= 1e-3 else '')
    rows = [
        row(name, f'achieved mean rate ({where})', f['rate_hz'], 'Hz', RATE_HZ, 'rate_hz setpoint',
            'within 1 % of 500 Hz', rate_err <= 0.01),
        row(name, f'p99 period error ({where})', p99 * 1e3, 'ms', floor * 1e3,
            "paced witness on the controller's CPU, same time (row below)", '< 1 ms', p99 < 1e-3),
        row('paced witness', f'a bare Python loop (no ROS, no work) paced as the controller (sleep, then spin to '
            f'each 2 ms tick) on {whose} during the run, half a period out of phase: p99 period error{verdict}',
            floor * 1e3, 'ms', None, '', 'baseline: what waking there cost at the time', None),
        *([] if steal is None else [
            row('host steal', f'CPU time the hypervisor took from {whose} during the run (/proc/stat: time that '
                f'CPU wanted to run and the host ran something else)', steal, '%', None, '',
                'baseline: ticks lost to the host', None)]),
        row(name, 'power-sample-to-command latency p50 (publish stamps, latest sample)',
            f['latency_p50_s'] * 1e3, 'ms', 1e3 / RATE_HZ, 'one control period', 'report', None),
        row(name, 'power-sample-to-command latency p99 (publish stamps, latest sample)',
            f['latency_p99_s'] * 1e3, 'ms', 1e3 / RATE_HZ, 'one control period', 'report', None),
    ]
    return rows + [
        row(name, "controller's own timer rate (its final /diagnostics)", f['ctl_rate_hz'], 'Hz', RATE_HZ,
            'rate_hz setpoint', 'within 1 %', abs(f['ctl_rate_hz'] - RATE_HZ) <= 0.01 * RATE_HZ),
        row(name, "controller's own tick period error p99", f['ctl_jitter_p99_s'] * 1e3, 'ms', None, '',
            '< 1 ms', f['ctl_jitter_p99_s'] < 1e-3),
        row(name, "controller's sample age at command p50 (receive -> publish)",
            f['ctl_latency_p50_s'] * 1e3, 'ms', None, '', 'report', None),
        row(name, "controller's sample age at command p99 (receive -> publish)",
            f['ctl_latency_p99_s'] * 1e3, 'ms', None, '', 'report', None),
    ]


if __name__ == '__main__':
    import json
    import sys
    pin = 'off' if '--pin-off' in sys.argv else 'auto'
    extra = [a for arg in sys.argv[2:] if arg != '--pin-off' for a in ('-p', arg)]    # e.g. pacing:=loop
    print(json.dumps(measure(float(sys.argv[1]) if len(sys.argv) > 1 else 10.0, extra=extra, pin=pin), indent=1))
