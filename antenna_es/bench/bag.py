"""``bench recorder``: bag_recorder's sustained lossless rate over the paper topics, and the writer's ceiling.

One publisher process per topic (``python -m antenna_es.bench.bag publish ...``)
steps its rate up until the recorder loses messages; the baseline is
:class:`~antenna_es.bag.writer.BagWriter` in-process on the same messages, next
to the bare ``mcap`` writer.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from antenna_es.bag.reader import BagReader
from antenna_es.bag.writer import BagWriter
from antenna_es.bench import BenchError, Row, benchmark, row
from antenna_es.bench._proc import cpu_seconds, status_kib

__all__ = ['PAPER_TOPICS', 'bench_recorder_rates', 'bench_recorder_step', 'bench_writer']

#: The paper run's fast topics (500 Hz of sim time each) and their types.
PAPER_TOPICS = {'/joint_states': 'sensor_msgs/msg/JointState',
                '/received_power': 'std_msgs/msg/Float64',
                '/effort_controller/commands': 'std_msgs/msg/Float64MultiArray',
                '/clock': 'rosgraph_msgs/msg/Clock'}
PAPER_RATE_HZ = 500.0


def _sample_cdr(msgtype: str) -> bytes:
    """A typical serialized message of ``msgtype`` (as the SIL nodes publish it)."""
    from rclpy.serialization import serialize_message

    from antenna_es.nodes.wire import message_class
    cls = message_class(msgtype)
    if msgtype == 'sensor_msgs/msg/JointState':
        msg = cls(name=['tilt', 'azimuth'], position=[0.1, 0.2], velocity=[0.3, 0.4], effort=[0.5, 0.6])
    elif msgtype == 'std_msgs/msg/Float64MultiArray':
        msg = cls(data=[0.1, -0.2])
    else:
        msg = cls()
    return serialize_message(msg)


def bench_writer(n_messages: int = 200_000, topics: dict[str, str] | None = None, repeat: int = 3) -> dict[str, float]:
    """In-process ceiling: messages/s of :class:`BagWriter` and of the bare ``mcap`` writer
    (same chunking and compression) writing the paper topics' serialized messages round robin.
    Best of ``repeat`` runs each (a shared machine only ever makes things slower).
    """
    from mcap.writer import CompressionType
    from mcap.writer import Writer as McapWriter
    topics = dict(PAPER_TOPICS if topics is None else topics)
    names = list(topics)
    payloads = [_sample_cdr(topics[t]) for t in names]
    k = len(names)
    t0 = 1_700_000_000_000_000_000
    best = {'bag_writer_msgs_per_s': 0.0, 'mcap_writer_msgs_per_s': 0.0}
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix='antenna_es_bench_') as tmp:
            start = time.perf_counter()
            with BagWriter(Path(tmp) / 'w') as bag:
                for name in names:
                    bag.add_topic(name, topics[name])
                write = bag.write
                for i in range(n_messages):
                    j = i % k
                    write(names[j], payloads[j], t0 + i, t0 + i)
            rate = n_messages / (time.perf_counter() - start)
            best['bag_writer_msgs_per_s'] = max(best['bag_writer_msgs_per_s'], rate)
            with open(Path(tmp) / 'plain.mcap', 'wb') as fh:
                start = time.perf_counter()
                mcap = McapWriter(fh, chunk_size=768 * 1024, compression=CompressionType.ZSTD)
                mcap.start(profile='ros2', library='bench')
                ids = [mcap.register_channel(name, 'cdr', mcap.register_schema(topics[name], 'ros2msg', b''))
                       for name in names]
                add = mcap.add_message
                for i in range(n_messages):
                    j = i % k
                    add(ids[j], t0 + i, payloads[j], t0 + i, i)
                mcap.finish()
                rate = n_messages / (time.perf_counter() - start)
            best['mcap_writer_msgs_per_s'] = max(best['mcap_writer_msgs_per_s'], rate)
    return best


def _publisher_main(argv: list[str]) -> int:
    """One benchmark publisher process: ``topic msgtype rate_hz count depth ready_file go_file``.

    Publishes ``count`` pre-serialized messages (reliable, keep_last ``depth``) paced at
    ``rate_hz`` in 1 ms ticks once ``go_file`` exists, waits for every ack and prints one
    JSON line ``{"sent", "elapsed_s", "acked"}``.  Exit 3 if nobody subscribes in 30 s.
    """
    import json
    import os

    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from antenna_es.nodes.wire import message_class
    topic, msgtype, rate_s, count_s, depth_s, ready_file, go_file = argv
    rate, count = float(rate_s), int(count_s)
    rclpy.init(args=[])
    try:
        node = rclpy.create_node(f'bench_pub_{os.getpid()}')
        pub = node.create_publisher(message_class(msgtype), topic,
                                    QoSProfile(depth=int(depth_s), reliability=ReliabilityPolicy.RELIABLE))
        data = _sample_cdr(msgtype)
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                print(f'error: nobody subscribed to {topic} within 30 s', flush=True)
                return 3
            time.sleep(0.01)
        Path(ready_file).touch()
        while not os.path.exists(go_file):
            if time.monotonic() > deadline + 30.0:
                print(f'error: no start signal ({go_file}) within 60 s', flush=True)
                return 3
            time.sleep(0.001)
        publish = pub.publish
        start = time.perf_counter()
        sent = 0
        while sent < count:
            due = min(count, int((time.perf_counter() - start) * rate) + 1)
            while sent < due:
                publish(data)
                sent += 1
            pause = start + sent / rate - time.perf_counter()
            if pause > 0:
                time.sleep(min(pause, 0.001))
        elapsed = time.perf_counter() - start
        acked = pub.wait_for_all_acked(Duration(seconds=30.0))
        print(json.dumps({'sent': sent, 'elapsed_s': elapsed, 'acked': bool(acked)}), flush=True)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0


def _peak_rss_mb(pid: int) -> float | None:
    try:
        return status_kib(pid, ('VmHWM',))['VmHWM'] / 1024.0
    except (OSError, KeyError):
        return None


def bench_recorder_step(rate_hz: float, duration_s: float = 3.0, topics: dict[str, str] | None = None,
                        publisher_depth: int = 1000, recorder_params: list[str] | None = None) -> dict[str, Any]:
    """One ``bag_recorder`` process and one publisher process per topic, each publishing
    ``rate_hz`` for ``duration_s``; stop the recorder with SIGINT and compare the bag's
    per-topic counts with what was sent.

    Returns ``offered_msgs_per_s`` (all topics), ``recorded``, ``sent``, ``lost`` per topic
    and in total, the recorder's exit code and peak RSS (MiB).
    """
    import json
    import signal
    import sys

    from antenna_es.launch import Graph, wait_for
    topics = dict(PAPER_TOPICS if topics is None else topics)
    count = max(1, int(round(rate_hz * duration_s)))
    out: dict[str, Any] = {'rate_hz_per_topic': rate_hz, 'topics': len(topics)}
    with tempfile.TemporaryDirectory(prefix='antenna_es_bench_') as tmp, Graph(log_dir=Path(tmp) / 'logs') as graph:
        bag_dir = Path(tmp) / 'rec'
        go = Path(tmp) / 'go'
        rec = graph.add('bag_recorder', ['-p', f'output:={bag_dir}', '-p', f'topics:=[{",".join(topics)}]']
                        + [x for p in (recorder_params or []) for x in ('-p', p)])
        pubs = []
        for i, (topic, msgtype) in enumerate(topics.items()):
            ready = Path(tmp) / f'ready{i}'
            pubs.append((topic, ready, graph.add(f'pub{i}', cmd=[
                sys.executable, '-m', 'antenna_es.bench.bag', 'publish', topic, msgtype, str(rate_hz),
                str(count), str(publisher_depth), str(ready), str(go)])))
        graph.start()
        wait_for(lambda: all(r.exists() for _, r, _ in pubs), 60.0, 'publishers matched with the recorder',
                 processes=[rec] + [p for _, _, p in pubs])
        cpu0 = cpu_seconds(rec.proc.pid)
        go.touch()
        wait_for(lambda: all(p.poll() is not None for _, _, p in pubs), duration_s * 10 + 60.0,
                 'publishers to finish', processes=[rec])
        reports = {}
        for topic, _, p in pubs:
            lines = [ln for ln in p.output().splitlines() if ln.startswith('{')]
            if p.returncode != 0 or not lines:
                raise BenchError(f'benchmark publisher of {topic} failed ({p.returncode}):\n{p.output()[-2000:]}')
            reports[topic] = json.loads(lines[-1])
        out['recorder_peak_rss_mb'] = _peak_rss_mb(rec.proc.pid)
        cpu1 = cpu_seconds(rec.proc.pid)
        out['recorder_cpu_s'] = None if cpu0 is None or cpu1 is None else cpu1 - cpu0
        out['exit_code'] = rec.stop(signal.SIGINT, timeout=30.0)
        with BagReader(bag_dir) as bag:
            recorded = {t: (bag.topics[t].message_count if t in bag.topics else 0) for t in topics}
    sent = {t: reports[t]['sent'] for t in topics}
    elapsed = max(r['elapsed_s'] for r in reports.values())
    out.update(sent=sent, recorded=recorded, lost={t: sent[t] - recorded[t] for t in topics},
               all_acked=all(r['acked'] for r in reports.values()), publish_s=elapsed,
               offered_msgs_per_s=sum(sent.values()) / elapsed)
    out['total_lost'] = sum(out['lost'].values())
    if out['recorder_cpu_s'] is not None:
        out['recorder_cpu_us_per_msg'] = 1e6 * out['recorder_cpu_s'] / max(1, sum(recorded.values()))
    return out


def bench_recorder_rates(rates_hz: tuple[float, ...] = (500, 1000, 2500, 5000, 7500, 10000),
                         duration_s: float = 3.0, topics: dict[str, str] | None = None,
                         attempts: int = 2, progress: Any = None, **step_kwargs: Any) -> list[dict[str, Any]]:
    """Step the per-topic rate up (one publisher process per topic, the paper topics by
    default) until the recorder loses messages in ``attempts`` runs in a row at one rate
    (on a shared machine one lossy run can be another job's CPU burst, so a rate passes
    when one attempt is lossless).  Returns every run's :func:`bench_recorder_step`
    result, each with ``attempt`` and ``passed`` (this rate passed) added.
    """
    steps = []
    for rate in rates_hz:
        runs = []
        for attempt in range(1, attempts + 1):
            res = bench_recorder_step(rate, duration_s, topics, **step_kwargs)
            res['attempt'] = attempt
            runs.append(res)
            if progress:
                progress(f"    {rate:g} Hz x {res['topics']} (attempt {attempt}): offered "
                         f"{res['offered_msgs_per_s']:.0f} msg/s, lost {res['total_lost']}, recorder "
                         f"{res.get('recorder_cpu_us_per_msg') or float('nan'):.1f} us CPU/msg, "
                         f"peak RSS {res['recorder_peak_rss_mb'] or float('nan'):.0f} MiB")
            if not res['total_lost'] and res['exit_code'] == 0:
                break
        passed = not runs[-1]['total_lost'] and runs[-1]['exit_code'] == 0
        for res in runs:
            res['passed'] = passed
        steps += runs
        if not passed:
            break
    return steps


@benchmark('recorder')
def bench_recorder_rows(quick: bool) -> list[Row]:
    """bag_recorder's sustained lossless messages/s over the paper topics, against the in-process writer.

    One publisher process per topic, the rate stepped up until loss."""
    import os
    rates = (2500, 5000, 7500) if quick else (1000, 2500, 5000, 7500, 10000, 12500)
    steps = bench_recorder_rates(rates, duration_s=2.0 if quick else 4.0)
    ok = [s for s in steps if s['passed'] and not s['total_lost']]
    best = max((s['offered_msgs_per_s'] for s in ok), default=0.0)
    nominal = max((s['rate_hz_per_topic'] * s['topics'] for s in ok), default=0.0)
    rss = max((s['recorder_peak_rss_mb'] or 0.0) for s in steps)
    cpu = [s['recorder_cpu_us_per_msg'] for s in ok if s.get('recorder_cpu_us_per_msg')]
    goal = 10 * PAPER_RATE_HZ * len(PAPER_TOPICS)
    ceiling = bench_writer(50_000 if quick else 200_000)
    lossy = [s for s in steps if s['total_lost']]
    lossy_rates = ', '.join(f"{s['offered_msgs_per_s']:.0f}" for s in lossy)
    note = (f'lossless up to {best:.0f} msg/s; '
            + (f'lossy runs at {lossy_rates} msg/s' if lossy else 'no lossy run')
            + (f'; recorder {min(cpu):.0f} us CPU/msg' if cpu else '')
            + f'; peak RSS {rss:.0f} MiB; load {os.getloadavg()[0]:.1f}')
    return [
        row('bag recorder', f'lossless msg/s, {len(PAPER_TOPICS)} topics, 1 process each ({note})', best,
            'msgs/s', ceiling['bag_writer_msgs_per_s'], 'BagWriter in-process, same messages',
            f'>= {goal:.0f}', nominal >= goal),
        row('bag writer', 'BagWriter msg/s in-process (paper topics round robin)',
            ceiling['bag_writer_msgs_per_s'], 'msgs/s', ceiling['mcap_writer_msgs_per_s'],
            'bare mcap.Writer, same chunks', '-', None),
    ]


if __name__ == '__main__':
    import sys
    if sys.argv[1:2] == ['publish']:
        sys.exit(_publisher_main(sys.argv[2:]))
    print('usage: python -m antenna_es.bench.bag publish TOPIC TYPE RATE_HZ COUNT DEPTH READY_FILE GO_FILE',
          file=sys.stderr)
    sys.exit(2)
