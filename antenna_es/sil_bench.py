"""SIL benchmarks for ``antenna-es bench``: lockstep real-time factor against its round-trip limit.

The lockstep graph needs one plant → controller → plant round trip per
control period, so its real-time factor is bounded by period / round trip.
The baseline is that round trip, measured in the same run with the same
message types (std_msgs/Float64 out, std_msgs/Float64MultiArray back) between
this process and a second one.

``python -m antenna_es.sil_bench pong`` is the echo process.
"""
from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

from antenna_es.bench import benchmark, row

PERIOD = 1.0 / 500.0


def _pong() -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64, Float64MultiArray
    rclpy.init()
    node = rclpy.create_node('bench_pong')
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Float64MultiArray, '/bench/pong', qos)
    out = Float64MultiArray()

    def echo(msg):
        out.data = [msg.data, msg.data]
        pub.publish(out)
    node.create_subscription(Float64, '/bench/ping', echo, qos)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def round_trip(n: int = 2000, busy_wait: float = 0.0) -> dict[str, float]:
    """Median / p99 two-process round trip of Float64 → Float64MultiArray, s.

    The ping side waits exactly as the plant's lockstep loop does (``FastTake``).
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64, Float64MultiArray
    from antenna_es.launch import Graph, wait_for
    with Graph() as g:
        pong = g.add('bench_pong', cmd=[sys.executable, '-m', 'antenna_es.sil_bench', 'pong'])
        g.start()
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=g.domain_id)
        try:
            node = rclpy.create_node('bench_ping', context=ctx)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
            pub = node.create_publisher(Float64, '/bench/ping', qos)
            from antenna_es.nodes._common import FastTake
            sub = node.create_subscription(Float64MultiArray, '/bench/pong', lambda m: None, qos)
            guard = node.create_guard_condition(lambda: None)
            fast = FastTake(node, sub, guard, busy_wait=busy_wait)      # the plant's own lockstep wait

            def matched() -> bool:
                ex.spin_once(timeout_sec=0.05)
                return pub.get_subscription_count() > 0 and node.count_publishers('/bench/pong') > 0
            wait_for(matched, 20.0, 'the pong process', processes=[pong])
            msg = Float64()
            rtts = []
            for i in range(n + 50):
                msg.data = float(i)
                t0 = time.perf_counter()
                pub.publish(msg)
                reply = None
                while reply is None or reply.data[0] != float(i):
                    reply = fast.take(1.0)
                    if reply is None:
                        break
                if i >= 50 and reply is not None:       # the first 50 warm up discovery paths
                    rtts.append(time.perf_counter() - t0)
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)
    rtts.sort()
    return {'median': statistics.median(rtts), 'p99': rtts[int(0.99 * (len(rtts) - 1))], 'n': len(rtts)}


@benchmark('lockstep')
def bench_lockstep(quick: bool) -> list:
    """Real-time factor of the lockstep paper run (posture red) vs the round-trip limit.

    The machine's speed drifts by tens of per cent from minute to minute here,
    so the full benchmark alternates round-trip measurement and SIL run three
    times and reports the medians (the spread is in the row's text); one run
    with ``--pin off`` shows what the CPU placement is worth.
    """
    from antenna_es.sil import RunConfig, run_sil
    reps = 1 if quick else 3
    duration = 5.0 if quick else 20.0
    rtts, rtfs = [], []
    with tempfile.TemporaryDirectory(prefix='antenna_es_bench_') as tmp:
        for i in range(reps):
            rtts.append(round_trip(500 if quick else 2000)['median'])
            res = run_sil(RunConfig(scenario='paper', duration=duration, out=Path(tmp) / f'bag{i}'), progress=None)
            rtfs.append(res.real_time_factor or 0.0)
        unpinned = None
        if not quick:
            res = run_sil(RunConfig(scenario='paper', duration=duration, out=Path(tmp) / 'unpinned', pin='off'),
                          progress=None)
            unpinned = res.real_time_factor or 0.0
    rt, rtf = statistics.median(rtts), statistics.median(rtfs)
    limit = PERIOD / rt
    spread = f'runs {", ".join(f"{v:.2f}" for v in rtfs)}' if reps > 1 else 'one run'
    rows = [
        row('lockstep SIL, paper, 500 Hz', f'real-time factor, median of {reps} ({duration:g} s sim, recorder on, '
            f'pair pinned; {spread})', rtf, 'x',
            limit, f'period / two-process round trip (median {rt * 1e3:.3f} ms)',
            '>= 5 and >= 70 % of the limit', rtf >= 5.0 and rtf >= 0.7 * limit),
        row('two-process round trip', f'Float64 -> Float64MultiArray, median of {reps} medians ('
            + ', '.join(f'{v * 1e3:.3f}' for v in rtts) + ' ms)', rt * 1e3, 'ms',
            None, '', 'baseline of the row above', None),
    ]
    if unpinned is not None:
        rows.append(row('lockstep SIL, paper, 500 Hz', f'real-time factor with --pin off ({duration:g} s sim, '
                        'recorder on)', unpinned, 'x', rtf, 'the pinned median above', 'info', None))
    return rows


if __name__ == '__main__':
    if sys.argv[1:] == ['pong']:
        sys.exit(_pong())
    print(round_trip())
