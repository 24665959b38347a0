"""SIL benchmarks for ``antenna-es bench``: lockstep real-time factor against its round-trip limit.

The lockstep graph needs one plant → controller → plant round trip per
control period, so its real-time factor is bounded by period / round trip.
The baseline is that round trip, measured in the same run with the same
message types (std_msgs/Float64 out, std_msgs/Float64MultiArray back) between
this process and a second one, in two ways:

* ``floor``: the way the SIL pair does it: both ends waiting with
  :class:`~antenna_es.nodes.rclpy_private.FastTake`, polling (yielding) for
  :data:`~antenna_es.sil.LOCKSTEP_BUSY_WAIT` as the lockstep nodes do, the
  messages as CDR bytes (:mod:`antenna_es.nodes.wire`), measured with the ping
  on plant_simulator's CPU and the pong on es_controller's
  (:func:`antenna_es.sil.cpu_layout`) and unpinned; the faster is the limit
  the no-recorder row is held to.  It is the fastest way two rclpy processes
  were found to do it, faster than sleeping waits (docs/nodes.md).
* ``floor`` with ``record``: the same plus a JointState from the ping side and
  bag_recorder on all three topics: a recorded step's five deliveries without
  any node logic, the limit the recorded row is held to.
* ``echo``: a plain rclpy echo node (``rclpy.spin``, message objects),
  unpinned: the usual rclpy round trip (the one the issue's limit of ≈ 7
  assumed).  The SIL beats it, so it is no bound; it is reported for
  comparison.

``python -m antenna_es.bench.lockstep pong echo|floor [BUSY_WAIT]`` is the pong process; the
floor's pong traces its steps as es_controller does when ``ANTENNA_ES_STEP_TRACE`` is set
(:mod:`antenna_es.nodes._trace`).
"""
from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from antenna_es.bench import BenchError, Row, benchmark, row
from antenna_es.bench.steptrace import breakdown, load, step_rows, traced
from antenna_es.nodes._trace import TAKEN, StepTrace, from_env

PERIOD = 1.0 / 500.0
PONGS = ('echo', 'floor')
PONG = 'bench_pong'         # the pong process's node name, and its trace's file name


def _pong(kind: str, busy_wait: float = 0.0) -> int:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import Float64, Float64MultiArray

    from antenna_es.nodes.qos import LOCKSTEP_QOS as qos
    from antenna_es.nodes.rclpy_private import FastTake, raw_publisher
    from antenna_es.nodes.wire import pack_pair, read_float64
    # SIGINT raises KeyboardInterrupt here instead of shutting the context down, so the replies can
    # still be delivered to a slow recorder on the way out (wait_for_all_acked needs the context)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(PONG)
    pub = node.create_publisher(Float64MultiArray, '/bench/pong', qos)
    trace = from_env(PONG) if kind == 'floor' else None
    try:
        if kind == 'echo':
            out = Float64MultiArray()

            def echo(msg):
                out.data = [msg.data, msg.data]
                pub.publish(out)
            node.create_subscription(Float64, '/bench/ping', echo, qos)
            rclpy.spin(node)
        else:
            sub = node.create_subscription(Float64, '/bench/ping', lambda m: None, qos, raw=True)
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            fast = FastTake(node, sub, node.create_guard_condition(lambda: None), executor, busy_wait)
            send = raw_publisher(pub)                   # as es_controller publishes its commands
            while rclpy.ok(context=node.context):
                raw = fast.take(0.5)
                if raw is not None:
                    if trace is None:
                        value = read_float64(raw)
                        send(pack_pair(value, value))
                    else:                               # marked as es_controller marks its steps
                        taken = time.perf_counter_ns()
                        value = read_float64(raw)
                        payload = pack_pair(value, value)
                        trace.mark(TAKEN, int(value), taken)
                        trace.send(send, payload, int(value))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if trace is not None:                   # first: the ack wait below may outlast the stop's patience
            trace.save()
        pub.wait_for_all_acked(Duration(seconds=5.0))
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def round_trip(n: int = 2000, pong: str = 'echo', busy_wait: float | None = None, record: bool = False,
               pin: bool = True, trace: bool = False) -> dict[str, Any]:
    """Median / mean / p99 two-process round trip of Float64 → Float64MultiArray, s.

    The ping side waits exactly as the plant's lockstep loop does (``FastTake``);
    ``pong`` is ``echo`` or ``floor`` (see the module text).  ``busy_wait``:
    how long both ends poll before sleeping (default: the lockstep run's
    :data:`~antenna_es.sil.LOCKSTEP_BUSY_WAIT` for ``floor``, 0 for ``echo``, whose
    pong is ``rclpy.spin``).  ``pin`` (floor): the ping on plant_simulator's CPU and
    the pong on es_controller's (:func:`antenna_es.sil.cpu_layout`), else where the
    scheduler puts them.  ``record`` (floor only): the ping also publishes a
    JointState after each ping, as the plant does, and bag_recorder records all
    three topics from the CPUs the SIL gives it: the round trip with the recorded
    run's five deliveries and no node logic.  The bag's counts are checked
    against what was sent.  ``trace`` (floor only): both ends mark each round
    trip as the SIL's traced nodes do, and ``breakdown`` holds
    :func:`antenna_es.bench.steptrace.breakdown` of the two traces (the ping
    is A, the pong B).
    """
    if pong not in PONGS:
        raise ValueError(f'pong {pong!r} is unknown; allowed: {", ".join(PONGS)}')
    if (record or trace) and pong != 'floor':
        raise ValueError('record and trace need pong floor')
    if record and trace:
        raise ValueError('record or trace, not both (the traced ping publishes no JointState)')
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    from antenna_es.launch import Graph, wait_for
    from antenna_es.nodes.qos import LOCKSTEP_QOS
    from antenna_es.nodes.rclpy_private import FastTake, raw_publisher
    from antenna_es.nodes.wire import JointStateWire, pack_float64, read_pair
    from antenna_es.sil import LOCKSTEP_BUSY_WAIT, RECORDER, cpu_layout
    floor = pong == 'floor'
    if busy_wait is None:
        busy_wait = LOCKSTEP_BUSY_WAIT if floor else 0.0
    layout = cpu_layout('lockstep', 'auto' if pin else 'off') if floor else {}
    cpus = layout.get('plant_simulator')
    own = os.sched_getaffinity(0)
    topics = ['/bench/ping', '/bench/pong', '/bench/js']
    tmp = tempfile.TemporaryDirectory(prefix='antenna_es_rt_') if record or trace else None
    traces = Path(tmp.name) / 'traces' if trace else None
    ping_trace = StepTrace(Path(tmp.name) / 'ping.npy', n + 50) if trace else None
    with Graph() as g:
        with traced(traces):
            proc = g.add(PONG, cmd=[sys.executable, '-m', 'antenna_es.bench.lockstep', 'pong', pong,
                                    str(float(busy_wait))], cpus=layout.get('es_controller'))
        procs = [proc]
        if record:
            bag = Path(tmp.name) / 'bag'
            procs.append(g.add(RECORDER, ['-p', f'output:={bag}', '-p', f'topics:={topics}'],
                               cpus=layout.get(RECORDER)))
        g.start()
        if cpus:
            os.sched_setaffinity(0, cpus)        # before init: the DDS threads inherit it
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=g.domain_id)
        try:
            node = rclpy.create_node('bench_ping', context=ctx)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            qos = LOCKSTEP_QOS                          # the SIL pair's QoS (depth 1000: a slow recorder loses nothing)
            pub = node.create_publisher(Float64, '/bench/ping', qos)
            js_pub = node.create_publisher(JointState, '/bench/js', qos) if record else None
            js_wire = JointStateWire(['tilt', 'azimuth']) if record else None
            send = raw_publisher(pub)
            send_js = raw_publisher(js_pub) if record else None
            sub = node.create_subscription(Float64MultiArray, '/bench/pong', lambda m: None, qos, raw=floor)
            guard = node.create_guard_condition(lambda: None)
            fast = FastTake(node, sub, guard, ex, busy_wait=busy_wait)      # the plant's own lockstep wait

            readers = 2 if record else 1

            def matched() -> bool:
                ex.spin_once(timeout_sec=0.05)
                return (pub.get_subscription_count() >= readers and node.count_publishers('/bench/pong') > 0
                        and (not record or (js_pub.get_subscription_count() > 0
                                            and node.count_subscribers('/bench/pong') >= 2)))
            wait_for(matched, 20.0, 'the pong process' + (' and the recorder' if record else ''), processes=procs)
            msg = Float64()
            rtts = []
            for i in range(n + 50):
                value = float(i)
                t0 = time.perf_counter()
                if ping_trace is not None:              # marked as plant_simulator marks its steps
                    payload = pack_float64(value)
                    ping_trace.send(send, payload, i)
                elif floor:                             # as plant_simulator publishes (nodes.wire)
                    send(pack_float64(value))
                    if js_pub is not None:
                        send_js(js_wire.pack(i, 0, (value, 0.0), (0.0, 0.0), (0.0, 0.0)))
                else:
                    msg.data = value
                    pub.publish(msg)
                while True:
                    reply = fast.take(1.0)
                    taken = time.perf_counter_ns()
                    if reply is None or (read_pair(reply)[0] if floor else reply.data[0]) == value:
                        if ping_trace is not None and reply is not None:
                            ping_trace.mark(TAKEN, i, taken)
                        break
                if i >= 50 and reply is not None:       # the first 50 warm up discovery paths
                    rtts.append(time.perf_counter() - t0)
            for writer in (pub, js_pub):                # the recorder may lag (a loaded machine): deliver first
                if writer is not None:
                    writer.wait_for_all_acked(Duration(seconds=5.0))
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)
            os.sched_setaffinity(0, own)
        pong_code = proc.stop()                         # the pong first: it delivers its replies on the way out
        pong_out = proc.output()[-1500:].strip() or 'no output'
        if record:
            codes = g.stop()
            if codes.get(RECORDER) != 0:
                raise BenchError(f'round trip: bag_recorder exited {codes.get(RECORDER)}')
    steps = None
    if trace:
        if not (traces / f'{PONG}.npy').is_file():
            raise BenchError(f'round trip: the pong wrote no step trace (exit {pong_code}): {pong_out}')
        steps = breakdown(ping_trace.marks, load(traces / f'{PONG}.npy'))
    if record:
        from antenna_es.bag.reader import BagReader
        with BagReader(bag) as reader:
            counts = {t: reader.topics[t].message_count if t in reader.topics else 0 for t in topics}
    if tmp is not None:
        tmp.cleanup()
    if record and set(counts.values()) != {n + 50}:
        raise BenchError(f'round trip: the recorder lost messages: {counts}, sent {n + 50} each')
    if not rtts:
        raise BenchError(f'round trip ({pong}): no reply within 1 s of any ping')
    rtts.sort()
    return {'median': statistics.median(rtts), 'mean': statistics.fmean(rtts),
            'p99': rtts[int(0.99 * (len(rtts) - 1))], 'n': len(rtts), 'breakdown': steps}


@benchmark('lockstep')
def bench_lockstep(quick: bool) -> list[Row]:
    """Real-time factor of the lockstep paper run (posture red) vs the round-trip limits.

    Two graphs, each held to the floor of what crosses its wire:

    * without the recorder (plant, controller, source: ``--no-record``) against
      the round-trip floor, the two-process round trip of the same message
      types done the pair's way: the issue's baseline;
    * recorded (the main job's graph): real-time factor >= 5 (issue #3's
      goal), next to the recorded-step floor: the same round trip plus a
      JointState and bag_recorder on all three topics, i.e. every delivery of
      a recorded step and no node logic.

    The recorded run against the bare floor is reported too: the recorder's
    three extra reliable deliveries a step are the reason it sits far below,
    and the recorded-step floor's own ratio to the bare floor shows the most
    any recorded run could reach.  A shared host's speed drifts by tens of
    per cent from minute to minute, so the full benchmark runs the
    no-recorder graph five times, each between two floors, and its ratio is
    the median of each run's ratio to the mean of its two floors; the
    recorded graph runs three times, alternating with its floor, and reports
    medians (the spread is in the rows' text).  A last pair, a floor and a
    no-recorder run back to back with both ends marking each step
    (``ANTENNA_ES_STEP_TRACE``), splits a step into publish calls, deliveries
    and node logic (:func:`~antenna_es.bench.steptrace.step_rows`).
    """
    from antenna_es.sil import RunConfig, run_sil
    reps = 1 if quick else 3
    # the host's speed drifts within minutes, so each no-recorder run is held to the floors measured
    # just before and after it, and the row's ratio is the median of those
    bare_reps = 1 if quick else 5
    duration = 5.0 if quick else 20.0
    # round trips per floor: about as many as the SIL run's steps, so a floor is exposed to the host's
    # bursts of steal for about as long as the run it bounds
    n = 500 if quick else 10000
    recorded, echoes, rtfs, bare = [], [], [], []

    def sil(name: str, **kw) -> float:
        out = None if kw.get('record') is False else Path(tmp) / name
        res = run_sil(RunConfig(scenario='paper', duration=duration, out=out, **kw), progress=None)
        return res.real_time_factor or 0.0

    def floor_now() -> float:
        return min(round_trip(n, 'floor')['mean'], round_trip(n, 'floor', pin=False)['mean'])
    with tempfile.TemporaryDirectory(prefix='antenna_es_bench_') as tmp:
        floors = [floor_now()]
        for i in range(bare_reps):
            bare.append(sil(f'norec{i}', record=False))
            floors.append(floor_now())
        for i in range(reps):
            recorded.append(round_trip(n, 'floor', record=True)['mean'])
            echoes.append(round_trip(n, 'echo')['mean'])
            rtfs.append(sil(f'bag{i}'))
        unpinned = None if quick else sil('unpinned', pin='off')
        # one more pair, back to back and both marked per step: where the time of a step goes (info
        # rows: a trace that could not be taken is reported, not a reason to lose the whole run)
        try:
            traced_floor = round_trip(n, 'floor', trace=True)['breakdown']
            with traced(Path(tmp) / 'traces') as folder:
                sil('traced', record=False)
            traced_sil = breakdown(*(load(folder / f'{node}.npy') for node in ('plant_simulator', 'es_controller')))
            split = step_rows(traced_sil, traced_floor)
        except BenchError as exc:
            print(f'warning: lockstep step split: {exc}', file=sys.stderr)
            split = [row('lockstep step split', f'not measured: {exc}'[:300], 0.0, 'us', None, '', 'info',
                         None)]
    # run i against the mean of floors i and i + 1 (rtf / limit = rtf * floor / period)
    pair_ratios = [r * (f0 + f1) / 2 / PERIOD for r, f0, f1 in zip(bare, floors, floors[1:])]
    floor, echo, rtf = statistics.median(floors), statistics.median(echoes), statistics.median(rtfs)
    rtf_bare, bare_ratio = statistics.median(bare), statistics.median(pair_ratios)
    rec_floor = statistics.median(recorded)
    limit, rec_limit, echo_limit = PERIOD / floor, PERIOD / rec_floor, PERIOD / echo

    def runs(values: list[float]) -> str:
        return f'runs {", ".join(f"{v:.2f}" for v in values)}' if len(values) > 1 else 'one run'

    def ms(values: list[float]) -> str:
        return ', '.join(f'{v * 1e3:.3f}' for v in values)
    goal = '>= 5 and >= 65 % of the limit'          # issue 14's floor for the one-implementation code
    bare_row = row('lockstep SIL, paper, 500 Hz', f'real-time factor without the recorder (plant, controller, '
                   f'source; --no-record), median of {bare_reps} ({duration:g} s sim, {runs(bare)}); ratio: median '
                   f'of each run against the mean of the floors just before and after it '
                   f'({", ".join(f"{r:.0%}" for r in pair_ratios)})', rtf_bare, 'x',
                   limit, f'period / round-trip floor (mean {floor * 1e3:.3f} ms, median)', goal,
                   rtf_bare >= 5.0 and bare_ratio >= 0.65)
    bare_row['ratio'] = bare_ratio
    rows = [
        bare_row,
        row('round-trip floor', f'Float64 -> Float64MultiArray as the SIL pair does it (FastTake polling, CDR '
            f'bytes), mean, the faster of the pair\'s CPUs and unpinned; median of {len(floors)}, one before and '
            f'after each run ({ms(floors)} ms)', floor * 1e3, 'ms', None, '', 'baseline of the row above', None),
        row('lockstep SIL, paper, 500 Hz', f'real-time factor recorded (the main job\'s graph), median of {reps} '
            f'({duration:g} s sim, {runs(rtfs)})', rtf, 'x', rec_limit,
            f'period / recorded-step floor (mean {rec_floor * 1e3:.3f} ms)',
            '>= 5 and >= 65 % of the limit', rtf >= 5.0 and rtf / rec_limit >= 0.65),
        row('recorded-step floor', f'the round-trip floor plus a JointState and bag_recorder on all three topics: '
            f'the five reliable deliveries of a recorded step, no node logic; mean, median of {reps} '
            f'({ms(recorded)} ms; bag counts checked)', rec_floor * 1e3, 'ms', None, '',
            'baseline of the row above', None),
        row('lockstep SIL, paper, 500 Hz', f'recorded real-time factor against the bare round-trip floor; the '
            f'recorded-step floor alone reaches {rec_limit / limit:.0%} of this limit (the recorder\'s three extra '
            f'reliable deliveries a step)', rtf, 'x', limit, 'period / round-trip floor', 'info', None),
        row('lockstep SIL, paper, 500 Hz', f'recorded real-time factor against a plain rclpy echo round trip '
            f'(rclpy.spin, message objects, unpinned; mean {echo * 1e3:.3f} ms, median of {reps}: {ms(echoes)} ms)',
            rtf, 'x', echo_limit, 'period / echo round trip', 'info (the echo is no bound: the SIL may beat it)',
            None),
    ]
    if unpinned is not None:
        rows.append(row('lockstep SIL, paper, 500 Hz', f'recorded real-time factor with --pin off ({duration:g} s '
                        'sim)', unpinned, 'x', rtf, 'the pinned median above', 'info', None))
    return rows + split


def _main(argv: list[str]) -> int:
    """``pong echo|floor [BUSY_WAIT]``: the pong process; no arguments: print both round trips."""
    if not argv:
        for kind in PONGS:
            print(kind, round_trip(pong=kind))
        return 0
    usage = 'usage: python -m antenna_es.bench.lockstep [pong echo|floor [BUSY_WAIT_S]]'
    if argv[0] != 'pong' or len(argv) not in (2, 3) or argv[1] not in PONGS:
        print(f'error: {" ".join(argv)!r} is not a pong command; {usage}', file=sys.stderr)
        return 2
    try:
        busy_wait = float(argv[2]) if len(argv) >= 3 else 0.0
    except ValueError:
        busy_wait = -1.0
    if not 0.0 <= busy_wait <= 0.01:
        print(f'error: BUSY_WAIT {argv[2]!r} must be a number of seconds in [0, 0.01]; {usage}', file=sys.stderr)
        return 2
    return _pong(argv[1], busy_wait)


if __name__ == '__main__':
    sys.exit(_main(sys.argv[1:]))
