"""The receiver model in the node graph: the plant's reports and the controller's view of its input.

Real processes in an isolated domain; every wait is a bounded condition on messages.
"""
from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, Vector3Stamped
from std_msgs.msg import Float64
from test_nodes_common import DEEP, LATCHED, set_params

from antenna_es.core.geometry import angles_to_direction

SOURCE = np.array([0.9, 0.6])


def _publish_source(probe) -> None:
    pub = probe.node.create_publisher(Vector3Stamped, '/signal_source/direction', LATCHED)
    d = Vector3Stamped()
    d.vector.x, d.vector.y, d.vector.z = angles_to_direction(SOURCE).tolist()
    pub.publish(d)
    probe._keep = pub                                   # (latched: the publisher must outlive the call)


def _controller_diags(probe) -> list:
    diags: list = []
    probe.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diags.extend(
        {kv.key: kv.value for kv in st.values} | {'_level': st.level, '_message': st.message}
        for st in m.status if st.hardware_id.endswith('es_controller')), 50)
    return diags


def test_lockstep_stamped_input_gives_the_receivers_rate_and_age(graph, probe):
    """A 50 Hz receiver 30 ms late behind a 500 Hz lockstep plant: the held report goes out every sample
    and the stamped copy tells the controller the report rate, its age, that a dither period of
    ε = 0.01 s holds only π reports, and that 30 ms + half the 20 ms hold is 4 ε, beyond the
    predicted limit 1.35 ε (ERROR, naming the numbers); a live ε still too small is refused."""
    power = probe.collect(Float64, '/received_power', DEEP)
    stamped = probe.collect(PointStamped, '/received_power_stamped', DEEP)
    diags = _controller_diags(probe)
    plant = graph.add('plant_simulator', ['-p', 'receiver.rate_hz:=50.0', '-p', 'receiver.latency_s:=0.03',
                                          '-p', 'publish_stamped:=true', '-p', 'initial_position:=[0.95, 0.62]',
                                          '-p', 'paused:=true'])
    ctl = graph.add('es_controller', ['-p', 'trigger:=sample', '-p', 'power_input:=stamped'])
    graph.start()
    _publish_source(probe)
    # sample 0 is volatile: a controller subscribed late counts its time from a later sample (ages 2 ms short)
    probe.spin_until(lambda: probe.node.count_subscribers('/received_power_stamped') >= 2
                     and probe.node.count_subscribers('/effort_controller/commands') >= 1, 60,
                     'the controller on the stamped power and the plant on the commands', [plant, ctl])
    assert set_params(probe, '/plant_simulator', {'paused': False})[0].successful
    probe.spin_until(lambda: any(float(d.get('input_rate_hz', 0)) > 0 for d in diags), 90,
                     lambda: f'controller diagnostics with the input statistics ({len(diags)} statuses, '
                             f'{len(power)} power samples seen); plant:\n{plant.output()[-1500:]}\n'
                             f'controller:\n{ctl.output()[-1500:]}', [plant, ctl])
    d = next(d for d in diags if float(d.get('input_rate_hz', 0)) > 0)
    assert abs(float(d['input_rate_hz']) - 50.0) < 0.5
    # age = 30 ms latency + 0..18 ms since the report was taken (it is held for 10 samples)
    assert 0.030 - 1e-9 <= float(d['input_age_p50_s']) <= 0.048 + 1e-9
    assert abs(float(d['samples_per_dither_period']) - 50.0 * 2 * np.pi * 0.01) < 0.05
    assert d['_level'] == DiagnosticStatus.ERROR, d['_message']
    assert '3.1 power reports per dither period' in d['_message']
    assert 'measured delay 40.0 ms' in d['_message'] and 'predicted unstable' in d['_message']
    refused = set_params(probe, '/es_controller', {'epsilon': 0.02})[0]
    assert not refused.successful and 'epsilon must exceed 0.02963 s' in refused.reason
    assert set_params(probe, '/es_controller', {'epsilon': 0.05})[0].successful
    # on the wire: one power message per sample, each report held for 10 of them
    n = min(len(power), len(stamped))
    assert n > 100
    t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in stamped[:n]])
    changes = np.flatnonzero(np.diff(t) != 0)
    assert np.all(np.diff(changes) == 10)
    np.testing.assert_array_equal([m.data for m in power[:n]], [m.point.x for m in stamped[:n]])


def test_realtime_plant_publishes_at_the_receiver_rate(graph, probe):
    """Realtime: a message only when a report arrives, each measured 10 ms after the last (100 Hz)."""
    stamped = probe.collect(PointStamped, '/received_power_stamped', DEEP)
    plant = graph.add('plant_simulator', ['-p', 'mode:=realtime', '-p', 'receiver.rate_hz:=100.0',
                                          '-p', 'receiver.latency_s:=0.02', '-p', 'publish_stamped:=true',
                                          '-p', 'publish_clock:=true'])
    graph.start()
    _publish_source(probe)
    probe.spin_until(lambda: len(stamped) >= 60, 30, 'power reports', [plant])
    t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in stamped])
    dt = np.diff(t)
    np.testing.assert_allclose(dt[1:], 0.01, atol=1e-9)      # on the 100 Hz grid of sim time
    assert 0 < dt[0] <= 0.01 + 1e-9                          # (the first: whenever the source came)
