"""Real-time scheduling and late-tick counting (issue 15): the parameter, its refusal, the diagnostics
keys, and what ``antenna-es run --mode realtime`` sets and prints.

Content only, no timing goal: on a loaded CI machine any tick may be late, so the counters are
checked to be there and whole, never to be small.  Waits are on conditions in message time (the
plant's sample count), each bounded.
"""
from __future__ import annotations

import os
import re
import signal
import sys

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3, Vector3Stamped
from test_nodes_common import LATCHED

PRIORITY = 10
#: granted, or refused with the system's reason (both are honest answers; which one depends on the machine)
SCHEDULING = re.compile(rf'^(SCHED_FIFO {PRIORITY}|normal \(rt_priority {PRIORITY} refused: .+\))$')
PLANT_KEYS = ('scheduling', 'periods_late', 'periods_skipped', 'schedule_resets', 'late_threshold_s',
              'lateness_max_s')
CONTROLLER_KEYS = ('scheduling', 'ticks_late', 'overruns', 'late_threshold_s', 'tick_lateness_max_s')


def _statuses(diags: list, node: str) -> list:
    return [st for msg in diags for st in msg.status if st.hardware_id.endswith('/' + node)]


def _values(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_realtime_plant_and_controller_report_scheduling_and_late_counts(graph, probe):
    diags = probe.collect(DiagnosticArray, '/diagnostics', 50)
    plant = graph.add('plant_simulator', ['-p', 'mode:=realtime', '-p', f'rt_priority:={PRIORITY}',
                                          '-p', 'publish_clock:=true'])
    ctl = graph.add('es_controller', ['-p', f'rt_priority:={PRIORITY}', '-p', 'use_sim_time:=true'])
    graph.start()
    src = probe.node.create_publisher(Vector3Stamped, '/signal_source/direction', LATCHED)
    src.publish(Vector3Stamped(vector=Vector3(x=0.0, y=0.70710678, z=0.70710678)))

    def running() -> bool:            # a second of simulated time with the controller answering
        p, c = _statuses(diags, 'plant_simulator'), _statuses(diags, 'es_controller')
        return (bool(p) and int(_values(p[-1]).get('samples', 0)) >= 500 and bool(c)
                and int(_values(c[-1]).get('commands_published', 0)) >= 100)
    probe.spin_until(running, 30, 'the plant at 500 samples and the controller at 100 commands', [plant, ctl])
    p = _values(_statuses(diags, 'plant_simulator')[-1])
    c = _values(_statuses(diags, 'es_controller')[-1])
    for values, keys in ((p, PLANT_KEYS), (c, CONTROLLER_KEYS)):
        assert set(keys) <= set(values), sorted(values)
        assert SCHEDULING.match(values['scheduling']), values['scheduling']
        assert values['late_threshold_s'] == '0.001000'               # half a 500 Hz period
    assert all(int(p[k]) >= 0 for k in ('periods_late', 'periods_skipped', 'schedule_resets'))
    assert int(c['ticks_late']) >= 0 and int(c['overruns']) >= 0
    assert ctl.stop(signal.SIGINT) == 0
    probe.spin_until(lambda: any(st.message.startswith('stopped') for st in _statuses(diags, 'es_controller')),
                     10, "the controller's final 'stopped' status")
    final = _values([st for st in _statuses(diags, 'es_controller') if st.message.startswith('stopped')][-1])
    assert set(CONTROLLER_KEYS) <= set(final) and int(final['commands_published']) >= 100
    assert f'SCHED_FIFO priority {PRIORITY}' in plant.output() or 'refused' in plant.output()


@pytest.mark.parametrize('args, words', [
    (['-p', 'rt_priority:=10', '-p', 'busy_wait:=0.001'], ["'busy_wait'", 'SCHED_FIFO']),
    (['-p', 'pacing:=clock'], ["'pacing'", 'use_sim_time:=true']),
])
def test_combinations_that_cannot_work_are_refused_with_a_reason(graph, args, words):
    node = graph.add('es_controller', args)
    graph.start()
    node.proc.wait(30)
    err = node.output()
    assert node.proc.returncode == 2 and all(w in err for w in words) and 'Traceback' not in err, err


class _FakeNode:
    """What ClockedTicks asks of a node: use_sim_time and a subscription."""

    def __init__(self, sim_time: bool = True) -> None:
        self.sim_time = sim_time

    def get_parameter(self, name: str):
        return type('P', (), {'value': self.sim_time})()

    def create_subscription(self, *args, **kwargs):
        return None


def _clock(t: float) -> bytes:
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = int(t), round((t - int(t)) * 1e9)
    return serialize_message(msg)


def test_clocked_ticks_tick_once_per_slot_of_clock_time():
    from antenna_es.errors import ConfigError
    from antenna_es.nodes.clocked import ClockedTicks
    ticks: list[float] = []
    clocked = ClockedTicks(_FakeNode(), 0.002, ticks.append)
    for k in [5, 5, 6, 7, 7, 9, 10]:                  # 500 Hz /clock: repeats ignored, a gap ticks once
        clocked.on_clock(_clock(k * 0.002))
    assert ticks == pytest.approx([0.010, 0.012, 0.014, 0.018, 0.020], abs=1e-12)
    fast: list[float] = []
    clocked = ClockedTicks(_FakeNode(), 0.002, fast.append)
    for k in range(20, 30):                          # a 1 kHz /clock: every other one reaches a slot
        clocked.on_clock(_clock(k * 0.001))
    assert fast == pytest.approx([0.020, 0.022, 0.024, 0.026, 0.028], abs=1e-12)
    with pytest.raises(ConfigError, match="'pacing' = clock .* use_sim_time:=true"):
        ClockedTicks(_FakeNode(sim_time=False), 0.002, fast.append)


class _Log:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, text: str) -> None:
        self.lines.append(('info', text))

    def warning(self, text: str) -> None:
        self.lines.append(('warning', text))


def test_set_rt_priority_sets_every_thread_or_says_why_not(monkeypatch):
    """Mocked: this test process itself must not turn SCHED_FIFO."""
    from antenna_es.nodes import runtime
    calls = []
    monkeypatch.setattr(runtime.os, 'sched_setscheduler', lambda tid, policy, param: calls.append((tid, policy)))
    log = _Log()
    assert runtime.set_rt_priority(log, 30, 'realtime loop') == 'SCHED_FIFO 30'
    tids = {int(t) for t in os.listdir('/proc/self/task')}
    assert {tid for tid, _ in calls} == tids
    assert all(policy & os.SCHED_FIFO == os.SCHED_FIFO for _, policy in calls)
    assert log.lines == [('info', f'realtime loop runs SCHED_FIFO priority 30 ({len(tids)} threads)')]

    def refuse(tid, policy, param):
        if policy != os.SCHED_OTHER:
            raise PermissionError(1, 'Operation not permitted')
    monkeypatch.setattr(runtime.os, 'sched_setscheduler', refuse)
    log = _Log()
    assert runtime.set_rt_priority(log, 30) == 'normal (rt_priority 30 refused: Operation not permitted)'
    (level, text), = log.lines
    assert level == 'warning' and 'CAP_SYS_NICE' in text and 'limits.conf' in text and 'normal scheduling' in text
    assert runtime.set_rt_priority(log, 0) == 'normal (rt_priority 0)'


def test_run_sets_real_time_priorities_in_realtime_only():
    from antenna_es.core.scenario import load_scenario
    from antenna_es.sil import REALTIME_RT_PRIORITY, node_parameters
    from antenna_es.sil.placement import helper_priorities
    scn = load_scenario('paper')
    rt = node_parameters(scn, [1.0, 1.0], 'realtime', 1.0)
    assert rt['plant_simulator']['rt_priority'] == rt['es_controller']['rt_priority'] == REALTIME_RT_PRIORITY > 0
    assert rt['es_controller']['busy_wait'] == 0.0                   # never polling under SCHED_FIFO
    ls = node_parameters(scn, [1.0, 1.0], 'lockstep', 1.0)
    assert ls['plant_simulator']['rt_priority'] == ls['es_controller']['rt_priority'] == 0
    helpers = helper_priorities('realtime', REALTIME_RT_PRIORITY)
    assert set(helpers) == {'signal_source', 'bag_recorder'}
    assert all(0 < p < REALTIME_RT_PRIORITY for p in helpers.values())
    assert helper_priorities('lockstep', 50) == {} and helper_priorities('realtime', 0) == {}   # loops off: none
    assert set(helper_priorities('realtime', 5).values()) == {4}                              # below the loops


def test_summary_lines_give_the_scheduling_and_the_late_counts_and_name_a_refusal():
    from antenna_es.sil.summary import realtime_lines, scheduling_refused
    plant = {'samples': '30000', 'periods_late': '12', 'periods_skipped': '4', 'schedule_resets': '2',
             'late_threshold_s': '0.001000'}
    ctl = {'commands_published': '29990', 'ticks_late': '0', 'overruns': '10', 'late_threshold_s': '0.001000'}
    sched = {'plant_simulator': 'SCHED_FIFO 50', 'es_controller': 'normal (rt_priority 50 refused: Operation not '
             'permitted)'}
    lines = realtime_lines(sched, plant, ctl)
    assert lines == ['scheduling: plant_simulator SCHED_FIFO 50, es_controller normal (rt_priority 50 refused: '
                     'Operation not permitted)',
                     'late: es_controller 0 of 29990 ticks late (> 1 ms), 10 slots missed; plant_simulator 12 of '
                     '30000 periods late (> 1 ms), 4 skipped (2 schedule resets)']
    seen: set[str] = set()
    warned = scheduling_refused({n: {'scheduling': v} for n, v in sched.items()}, seen)
    assert len(warned) == 1 and warned[0].startswith('warning: es_controller runs with normal (rt_priority 50')
    assert scheduling_refused({n: {'scheduling': v} for n, v in sched.items()}, seen) == []     # once
    assert realtime_lines({}, {}, {}) == []


@pytest.mark.skipif(not hasattr(os, 'SCHED_FIFO'), reason='no SCHED_FIFO here')
def test_set_rt_priority_of_a_running_process_covers_its_threads(tmp_path):
    """As run_sil gives signal_source and the recorder theirs: granted (then every thread is
    SCHED_FIFO) or refused with the reason, whichever this machine allows; the child only sleeps."""
    from antenna_es.launch import Graph
    code = 'import threading, time; [threading.Thread(target=time.sleep, args=(60,), daemon=True).start() ' \
           'for _ in range(3)]; print("up", flush=True); time.sleep(60)'
    with Graph(log_dir=tmp_path) as graph:
        proc = graph.add('threads', cmd=[sys.executable, '-c', code])
        graph.start()
        from antenna_es.launch import wait_for
        wait_for(lambda: 'up' in proc.output(), 20.0, 'the child up', processes=[proc])
        text = proc.set_rt_priority(PRIORITY)
        if text == f'SCHED_FIFO {PRIORITY}':
            tids = [int(t) for t in os.listdir(f'/proc/{proc.proc.pid}/task')]
            assert len(tids) >= 4 and all(os.sched_getscheduler(t) & 0xff == os.SCHED_FIFO for t in tids)
        else:
            assert text.startswith(f'normal (SCHED_FIFO {PRIORITY} refused: '), text
