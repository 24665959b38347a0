"""Every shipped scenario through ``antenna-es run`` (real processes, lockstep, a bag), briefly.

The six runs start together (each in its own ROS domain) in a module fixture;
each test then reads its bag.  Scripted events are moved into the short run
(depoint's first step to t = 0.8 s, a dropout at 0.6-1.0 s) by writing a copy
of the scenario YAML, so the bag's ``custom_data`` describes what ran.
With a moving source or a beacon the source answers every /clock tick and the
plant waits for it (source_sync): the SIL then equals ``core.loop.simulate``.
"""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from antenna_es.bag.reader import BagReader
from antenna_es.core.beacon import Beacon
from antenna_es.core.loop import simulate
from antenna_es.core.scenario import config_dir, load_scenario

DURATION = 1.5
NAMES = ('paper', 'ku_1m2', 'depoint', 'leo_pass', 'fading', 'dropout')
#: ku_1m2 behind a slow, late, filtered, jittery and lossy beacon receiver (core.receiver)
RECEIVER = {'rate_hz': 100.0, 'latency_s': 0.03, 'jitter_s': 0.004, 'time_constant_s': 0.01,
            'drop_probability': 0.05}
STEP_T = 0.8
DROPOUT = (0.6, 1.0)
PARALLEL = 3
TOPICS = ['/signal_source/direction', '/signal_source/level', '/signal_source/angles', '/joint_states',
          '/received_power']


def _short_yaml(name: str, tmp: Path) -> Path:
    base = 'ku_1m2' if name == 'receiver' else name
    data = yaml.safe_load((config_dir() / 'scenarios' / f'{base}.yaml').read_text())
    if name == 'receiver':
        data['receiver'] = dict(RECEIVER)
    if name == 'depoint':
        data['source']['steps'][0][0] = STEP_T
    if name == 'dropout':
        data['beacon']['dropouts'] = [list(DROPOUT)]
    path = tmp / f'{name}.yaml'
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('sil_scenarios')
    pending = [*NAMES, 'receiver']
    active: dict[str, tuple[subprocess.Popen, float]] = {}
    done: dict[str, dict] = {}
    deadline = time.monotonic() + 240
    while pending or active:
        while pending and len(active) < PARALLEL:
            name = pending.pop(0)
            path = _short_yaml(name, tmp)
            out = tmp / f'bag_{name}'
            log = open(tmp / f'{name}.log', 'w')
            cmd = [sys.executable, '-m', 'antenna_es.cli', 'run', '--scenario', str(path), '--duration',
                   str(DURATION), '--out', str(out)]
            active[name] = (subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, text=True), time.monotonic())
            done[name] = {'yaml': path, 'out': out, 'log': tmp / f'{name}.log'}
        for name, (proc, t0) in list(active.items()):
            if proc.poll() is not None:
                done[name]['rc'] = proc.returncode
                done[name]['wall'] = time.monotonic() - t0
                del active[name]
        if time.monotonic() > deadline:
            for proc, _ in active.values():
                proc.kill()
            pytest.fail(f'scenario runs still going after 240 s: {sorted(active)}')
        time.sleep(0.1)
    for info in done.values():
        info['output'] = info['log'].read_text()
    return done


def _bag(info: dict) -> dict:
    assert info['rc'] == 0, info['output'][-4000:]
    with BagReader(info['out']) as bag:
        series = bag.read_many(TOPICS)
        custom = bag.custom_data
    return {'custom': custom, **series}


@pytest.mark.parametrize('name', NAMES)
def test_scenario_runs_and_the_bag_follows_its_source(runs, name):
    info = runs[name]
    data = _bag(info)
    scn = load_scenario(str(info['yaml']))
    assert 'Traceback' not in info['output']
    n = int(round(DURATION * scn.rate_hz))
    assert len(data['/joint_states']['t']) == n
    d = data['/signal_source/direction']
    stamps = d['stamp']
    assert len(stamps) >= 1
    want = np.array([scn.source.direction_at(float(t)) for t in stamps])
    np.testing.assert_allclose(d['vector'], want, rtol=0, atol=1e-12)
    a = data['/signal_source/angles']
    np.testing.assert_array_equal(a['stamp'], stamps)
    np.testing.assert_allclose(a['vector'][:, :2], [scn.source.angles_at(float(t)) for t in stamps], atol=1e-12)
    level = data['/signal_source/level']['data']
    assert len(level) == len(stamps)
    moving = not scn.source.is_static or scn.beacon.active
    if moving:                       # one source sample per /clock tick, each at its tick
        ticks = np.arange(n) / scn.rate_hz
        assert set(np.round(ticks, 9)) <= set(np.round(stamps, 9))
    if not scn.beacon.active:
        assert np.all(level == 0.0)
    # the bag alone is enough to rebuild the scenario (analyze's pointing loss needs the beamwidth)
    custom = data['custom']
    from antenna_es.analysis.bag_adapter import scenario_from_custom_data
    rebuilt = scenario_from_custom_data(custom)
    assert rebuilt is not None and rebuilt.source == scn.source and rebuilt.beacon == scn.beacon
    if scn.power.model != 'paper':
        assert float(custom['beamwidth']) == pytest.approx(scn.power.beamwidth)


def test_depoint_steps_at_the_scripted_time(runs):
    d = _bag(runs['depoint'])['/signal_source/angles']
    scn = load_scenario(str(runs['depoint']['yaml']))
    t, th = d['stamp'], d['vector'][:, :2]
    before, after = th[t < STEP_T - 1e-9], th[t >= STEP_T]
    assert len(before) and len(after)
    np.testing.assert_allclose(before, np.broadcast_to(scn.source.theta, before.shape), atol=1e-12)
    np.testing.assert_allclose(after - scn.source.theta, np.broadcast_to([0.010384, 0.0], after.shape), atol=1e-12)
    assert t[t >= STEP_T].min() == pytest.approx(STEP_T, abs=1e-9)      # at the first tick of the step


def test_leo_pass_sil_equals_the_headless_loop(runs):
    """Moving source in lockstep: the plant measures with the source of t_k (source_sync)."""
    info = runs['leo_pass']
    data = _bag(info)
    scn = load_scenario(str(info['yaml']))
    d = data['/signal_source/direction']
    assert np.ptp(d['vector'], axis=0).max() > 1e-3                      # it moved
    ref = simulate(scn, theta0=scn.posture(scn.sil['posture']), duration=DURATION)
    js = data['/joint_states']
    np.testing.assert_allclose(js['stamp'], ref.t, atol=1e-9)
    np.testing.assert_allclose(js['position'], ref.theta[:, 0, :], rtol=0, atol=1e-9)
    np.testing.assert_allclose(data['/received_power']['data'], ref.power[:, 0], rtol=0, atol=1e-9)


def test_receiver_sil_equals_the_headless_loop(runs):
    """A 100 Hz receiver, 30 ms late, filtered, jittery, lossy: the lockstep plant publishes its held
    output every period and the controller answers each, so the run is core.loop.simulate's."""
    info = runs['receiver']
    data = _bag(info)
    scn = load_scenario(str(info['yaml']))
    assert scn.receiver.latency_s == RECEIVER['latency_s']
    ref = simulate(scn, theta0=scn.posture(scn.sil['posture']), duration=DURATION)
    p = data['/received_power']['data']
    np.testing.assert_allclose(p, ref.power[:, 0], rtol=0, atol=1e-9)
    assert len(np.unique(p)) < 0.3 * len(p)          # held between reports: far fewer values than samples
    np.testing.assert_allclose(data['/joint_states']['position'], ref.theta[:, 0, :], rtol=0, atol=1e-9)


def test_fading_level_is_the_seeded_beacon_and_reaches_the_power(runs):
    info = runs['fading']
    data = _bag(info)
    scn = load_scenario(str(info['yaml']))
    lv = data['/signal_source/level']
    stamps = data['/signal_source/direction']['stamp']
    beacon = Beacon(scn.beacon, scn.seed)
    want = np.array([beacon.level_db(float(t)) for t in stamps])
    np.testing.assert_allclose(lv['data'], want, rtol=0, atol=1e-12)
    assert np.ptp(lv['data']) > 0.0
    ref = simulate(scn, theta0=scn.posture(scn.sil['posture']), duration=DURATION)
    np.testing.assert_allclose(data['/received_power']['data'], ref.power[:, 0], rtol=0, atol=1e-9)


def test_dropout_level_and_power_show_no_signal(runs):
    info = runs['dropout']
    data = _bag(info)
    scn = load_scenario(str(info['yaml']))
    t = data['/signal_source/direction']['stamp']
    level = data['/signal_source/level']['data']
    inside = (t >= DROPOUT[0]) & (t < DROPOUT[1])
    assert inside.any() and (~inside).any()
    assert np.all(level[inside] == -1000.0)            # signal_source.DROPOUT_DB: no signal
    assert np.all(level[~inside] == 0.0)
    power = data['/received_power']['data']
    tk = np.arange(len(power)) / scn.rate_hz
    floor = scn.power.floor_dbm
    in_k = (tk >= DROPOUT[0]) & (tk < DROPOUT[1])
    assert np.all(np.abs(power[in_k] - floor) < 0.5)   # only the noise floor (+ 0.05 dB noise)
    assert np.all(power[tk < DROPOUT[0]] > floor + 30)
    # After the dropout the beacon is back (level 0 dB above); whether the dish is still on the beam
    # depends on the controller's signal-lost gate (scenario controller.p_min), not on the plant.


def test_signal_source_motion_and_beacon_live(graph, probe):
    """Live motion/beacon changes: accepted ones show on the topics, bad ones answer the core's reason."""
    from geometry_msgs.msg import Vector3Stamped
    from std_msgs.msg import Float64
    from test_nodes_common import LATCHED, get_params, set_params

    from antenna_es.core.source import SourceParams
    dirs = probe.collect(Vector3Stamped, '/signal_source/direction', LATCHED)
    levels = probe.collect(Float64, '/signal_source/level', LATCHED)
    src = graph.add('signal_source', ['-p', 'rate_hz:=20.0'])
    graph.start()
    probe.spin_until(lambda: dirs and levels, 20, 'direction and level', [src])
    ok = set_params(probe, 'signal_source', {'motion': 'step', 'steps': '[0.0, 0.1, -0.2]'})
    assert all(r.successful for r in ok), [r.reason for r in ok]
    want = SourceParams(motion='step', steps=((0.0, 0.1, -0.2),)).direction_at(1.0)
    probe.spin_until(lambda: np.allclose([dirs[-1].vector.x, dirs[-1].vector.y, dirs[-1].vector.z], want,
                                         atol=1e-12), 10, 'the stepped direction', [src])
    assert set_params(probe, 'signal_source', {'dropouts': '[[0.0, 1.0e9]]'})[0].successful
    probe.spin_until(lambda: levels[-1].data == -1000.0, 10, 'dropout level', [src])
    bad = [({'motion': 'waypoints'}, 'waypoints'), ({'steps': '[1, 2]'}, 'steps'),
           ({'steps': 'not: [yaml'}, 'steps'), ({'dropouts': '[[5.0, 1.0]]'}, 'dropouts'),
           ({'peak_elevation': 2.0}, 'peak_elevation'), ({'motion': 'spiral'}, 'motion'),
           ({'pass_duration': -1.0}, 'pass_duration'), ({'fading_corr_time': 0.0}, 'fading_corr_time')]
    names = ['motion', 'steps', 'dropouts', 'peak_elevation', 'waypoints', 'waypoints_file', 'pass_duration']
    before = get_params(probe, 'signal_source', names)
    for change, word in bad:          # one parameter per call: set_parameters is not atomic
        res = set_params(probe, 'signal_source', change)[0]
        assert not res.successful and word in res.reason, (change, res.reason)
    assert get_params(probe, 'signal_source', names) == before
    assert set_params(probe, 'signal_source', {'waypoints': '[[0, 0.5, 1.0], [10, 0.6, 1.1]]'})[0].successful
    assert set_params(probe, 'signal_source', {'motion': 'waypoints'})[0].successful
    res = set_params(probe, 'signal_source', {'waypoints_file': '/no/such/file.csv'})[0]
    assert not res.successful and 'waypoints_file' in res.reason and '/no/such/file.csv' in res.reason
    assert src.stop() == 0


def test_signal_source_tle_motion(graph, probe):
    """motion tle: the published direction lies on the satellite's track; a tle without start is refused."""
    from geometry_msgs.msg import Vector3Stamped
    from test_nodes_common import LATCHED, set_params

    from antenna_es.core.geometry import angle_between
    scn = load_scenario('leo_tle')
    src_params = scn.source
    dirs = probe.collect(Vector3Stamped, '/signal_source/direction', LATCHED)
    args = ['rate_hz:=20.0', 'motion:=tle', 'tle_file:=tle/iss_2019-12-09.tle', f'site:={list(src_params.site)}',
            f'start_utc:={src_params.start_utc}']
    src = graph.add('signal_source', [w for a in args for w in ('-p', a)])
    graph.start()
    probe.spin_until(lambda: len(dirs) >= 3, 30, 'three tle directions', [src])
    track = np.stack([src_params.direction_at(t) for t in np.arange(0.0, 120.0, 0.01)])
    for msg in dirs[-3:]:
        d = np.array([msg.vector.x, msg.vector.y, msg.vector.z])
        assert np.min(angle_between(track, d)) < 1e-4          # on the pass (t: seconds since the node started)
    res = set_params(probe, 'signal_source', {'start_utc': ''})[0]
    assert not res.successful and 'start_utc' in res.reason, res.reason
    assert src.stop() == 0
