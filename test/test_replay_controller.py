"""Open-loop check: a bag's /received_power replayed into a live es_controller (issue 4)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

T0 = 1_700_000_000_000_000_000
EXE = str(Path(sys.prefix) / 'bin' / 'antenna-es')
H = 0.2                      # the replayed cost h = p0 − p


def test_replayed_power_drives_a_live_controller(graph, probe, tmp_path):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64, Float64MultiArray

    from antenna_es.bag import BagWriter
    bag = tmp_path / 'power_only'
    reliable = [{'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile'}]
    with BagWriter(bag) as w:
        w.add_topic('/received_power', 'std_msgs/msg/Float64', offered_qos_profiles=reliable)
        for i in range(1500):                                    # 3 s at 500 Hz of p = 1 − h
            w.write('/received_power', serialize_message(Float64(data=1.0 - H)), T0 + i * 2_000_000)

    # (send time, data): the senders' DDS source timestamps, so the windows below are the nodes' own
    # times, not when a loaded probe got round to a callback
    commands: list = []
    power: list = []
    probe.node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                   lambda m, i: commands.append((i['source_timestamp'] * 1e-9, list(m.data))), 2000)
    probe.node.create_subscription(Float64, '/received_power',
                                   lambda m, i: power.append(i['source_timestamp'] * 1e-9), 2000)
    ctrl = graph.add('es_controller', ['-p', 'rate_hz:=500.0', '-p', 'k1:=0.2', '-p', 'k2:=0.1',
                                       '-p', 'epsilon:=0.01', '-p', 'p0:=1.0', '-p', 'power_timeout:=0.2',
                                       '-p', 'resume_ramp_s:=0.0'])
    ctrl.start()
    probe.spin_until(lambda: probe.node.count_subscribers('/received_power') > 1, 30.0,
                     'es_controller to subscribe to /received_power', processes=[ctrl])
    replay = graph.add('replay', cmd=[EXE, 'replay', str(bag), '--wait-for-subscribers', '10'])
    replay.start()
    probe.spin_until(lambda: replay.poll() is not None, 40.0, 'the replay to finish', processes=[ctrl])
    assert replay.returncode == 0, replay.output()
    probe.spin_until(lambda: power and commands and commands[-1][0] > power[-1] + 0.6, 10.0,
                     'commands 0.6 s after the last replayed sample')
    t_stop = power[-1]                                           # the replayed stream's last sample

    tau = np.array([c for _, c in commands])
    live = np.abs(tau[:, 0]) > 0
    assert live.sum() > 300              # the controller answered the replayed samples (1500 at full rate)
    active = tau[live]
    # the law: τ = (k/ε) u(φ) h with u = (cos, sin): |τ1| ≤ 20 h, RMS τ1 ≈ 20 h/√2, τ2/τ1 RMS ≈ k2/k1
    assert np.max(np.abs(active[:, 0])) <= 20.0 * H + 1e-9
    assert np.sqrt(np.mean(active[:, 0] ** 2)) == pytest.approx(20.0 * H / np.sqrt(2), rel=0.1)
    ratio = np.sqrt(np.mean(active[:, 1] ** 2)) / np.sqrt(np.mean(active[:, 0] ** 2))
    assert abs(ratio - 0.5) < 0.05
    # once the replayed stream stops, the watchdog (power_timeout 0.2 s) zeroes the output
    late = [c for t, c in commands if t > t_stop + 0.2 + 0.002 + 0.1]   # + a period + delivery
    assert late and all(c == [0.0, 0.0] for c in late)

