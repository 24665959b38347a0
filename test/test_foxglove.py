"""Foxglove, as a user meets it (issue 17): ``antenna-es run --foxglove`` serves the run on a Foxglove
WebSocket server, whose channels decode per their advertised schemas and whose parameter panel sets the
controller's parameters with the controller's own validation; the recorded bag carries the scene as a
MarkerArray that rosbags decodes.

One lockstep run (module fixture) serves both: a WebSocket client (the ``websockets`` package) connects
once the graph is up, sets parameters and subscribes to every channel before the plant is unpaused, and
collects until the server closes at the end of the run.
"""
from __future__ import annotations

import base64
import json
import math
import re
import struct
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from antenna_es.core.geometry import boresight
from antenna_es.launch import wait_for

SUBPROTOCOL = 'foxglove.sdk.v1'
ROS_TOPICS = ('/received_power', '/joint_states', '/effort_controller/commands', '/signal_source/direction',
              '/es_controller/mode', '/diagnostics')
DERIVED = ('/antenna_es/pointing_error', '/antenna_es/scene')
BAG_TOPICS = ('/antenna_es/markers', '/antenna_es/pointing_error')
DURATION = 2.0          # s of sim time: 20 marker arrays at 10 Hz
WAIT = 30.0             # s: bound of every wait on the server (conditions, not sleeps)


def rotate(q, v):
    """Rotate ``v`` by the unit quaternion ``q`` = (x, y, z, w)."""
    x, y, z, w = q
    u = np.array([x, y, z])
    v = np.asarray(v, dtype=float)
    return 2 * np.dot(u, v) * u + (w * w - np.dot(u, u)) * v + 2 * w * np.cross(u, v)


class FoxgloveClient:
    """A minimal Foxglove WebSocket client: JSON control messages, binary message data."""

    def __init__(self, url: str) -> None:
        from websockets.sync.client import connect
        self.ws = connect(url, subprotocols=[SUBPROTOCOL], open_timeout=WAIT).__enter__()
        self.server_info: dict | None = None
        self.channels: dict[str, dict] = {}            # topic -> advertised channel
        self.statuses: list[dict] = []
        self.answers: dict[str, list[dict]] = {}       # request id -> parameters
        self.updates: list[dict] = []                  # parameters pushed to a parameter subscription
        self.messages: dict[str, list[bytes]] = defaultdict(list)
        self._sub_topic: dict[int, str] = {}
        self.closed = False

    def _handle(self, frame) -> None:
        if isinstance(frame, bytes):
            if frame[0] == 1:                          # message data: subscription id, log time, payload
                sub_id, _log_time = struct.unpack_from('<IQ', frame, 1)
                self.messages[self._sub_topic[sub_id]].append(frame[13:])
            return
        msg = json.loads(frame)
        op = msg['op']
        if op == 'serverInfo':
            self.server_info = msg
        elif op == 'advertise':
            for ch in msg['channels']:
                self.channels[ch['topic']] = ch
        elif op == 'status':
            self.statuses.append(msg)
        elif op == 'parameterValues' and msg.get('id'):
            self.answers[msg['id']] = msg['parameters']
        elif op == 'parameterValues':
            self.updates += msg['parameters']

    def pump_until(self, condition, what: str, timeout: float = WAIT) -> None:
        from websockets.exceptions import ConnectionClosed
        deadline = time.monotonic() + timeout
        while not condition():
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f'no {what} within {timeout:g} s')
            try:
                self._handle(self.ws.recv(timeout=min(left, 0.5)))
            except TimeoutError:
                continue
            except ConnectionClosed:
                self.closed = True
                if not condition():
                    raise AssertionError(f'the server closed the connection before {what}') from None
                return

    def send(self, **msg) -> None:
        self.ws.send(json.dumps(msg))

    def subscribe_all(self) -> None:
        subs = []
        for i, (topic, ch) in enumerate(sorted(self.channels.items()), start=1):
            self._sub_topic[i] = topic
            subs.append({'id': i, 'channelId': ch['id']})
        self.send(op='subscribe', subscriptions=subs)

    def request(self, op: str, request_id: str, **fields) -> list[dict]:
        self.send(op=op, id=request_id, **fields)
        self.pump_until(lambda: request_id in self.answers, f'answer to {op} {request_id}')
        return self.answers[request_id]

    def collect_until_closed(self, timeout: float) -> None:
        try:
            self.pump_until(lambda: self.closed, 'the end of the run', timeout)
        finally:
            self.ws.close()


def field(msg, path: str):
    """Evaluate a layout's message path (``/topic.a.b[0]``, topic stripped) on a decoded message."""
    value = msg
    for name, index in re.findall(r'\.(\w+)(?:\[(\d+)\])?', path[path.index('.'):]):
        value = getattr(value, name)
        if index:
            value = value[int(index)]
    return value


def ros_decoder(channel: dict):
    """A CDR decoder built from the channel's advertised ros2msg schema (rosbags' type parser)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    assert channel['encoding'] == 'cdr' and channel['schemaEncoding'] == 'ros2msg'
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(channel['schema'], channel['schemaName']))
    return lambda raw: store.deserialize_cdr(raw, channel['schemaName'])


def protobuf_decoder(channel: dict):
    """A protobuf decoder built from the channel's advertised FileDescriptorSet."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    assert channel['encoding'] == 'protobuf' and channel['schemaEncoding'] == 'protobuf'
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel['schema']))
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(channel['schemaName']))
    return cls.FromString


@pytest.fixture(scope='module')
def foxglove_run(tmp_path_factory):
    """A lockstep run with --foxglove 0 (any free port), recorded; the client's session during it."""
    from antenna_es.sil import RunConfig, run_sil
    session: dict = {}

    def on_graph(graph):
        server = graph.nodes['foxglove_server']
        found: list[str] = []

        def serving() -> bool:
            found[:] = re.findall(r'serving on (ws://[\d.]+:\d+)', server.output())
            return bool(found)
        wait_for(serving, WAIT, 'foxglove_server to report its address', processes=[server])
        client = FoxgloveClient(found[0])
        session['url'], session['client'] = found[0], client
        client.pump_until(lambda: client.server_info is not None and set(ROS_TOPICS + DERIVED) <= set(client.channels),
                          'serverInfo and every channel advertised')
        client.subscribe_all()
        # the parameter panel: all of es_controller's, one accepted change, one refused
        everything = client.request('getParameters', 'all', parameterNames=[])
        session['all'] = {p['name']: p['value'] for p in everything}
        k1 = session['all']['/es_controller.k1']
        session['k1_before'] = k1
        client.send(op='subscribeParameterUpdates', parameterNames=['/es_controller.k1'])
        session['accepted'] = client.request('setParameters', 'ok',
                                             parameters=[{'name': '/es_controller.k1', 'value': k1 + 0.25,
                                                          'type': 'float64'}])
        session['refused'] = client.request('setParameters', 'bad',
                                            parameters=[{'name': '/es_controller.k1', 'value': -1.0,
                                                         'type': 'float64'}])
        client.pump_until(lambda: any(s['level'] == 2 for s in client.statuses), 'the refusal status')
        client.pump_until(lambda: any(p['value'] == k1 + 0.25 for p in client.updates),
                          'the accepted change pushed to the parameter subscription')
        session['collector'] = threading.Thread(target=client.collect_until_closed, args=(120.0,), daemon=True)
        session['collector'].start()

    out = tmp_path_factory.mktemp('foxglove') / 'bag'
    result = run_sil(RunConfig(duration=DURATION, out=out, foxglove=0), progress=None, on_graph=on_graph)
    session['collector'].join(timeout=WAIT)
    assert not session['collector'].is_alive(), 'the server did not close the connection at the end of the run'
    return result, session


def test_run_serves_every_channel_on_localhost_with_the_sdk_subprotocol(foxglove_run):
    result, session = foxglove_run
    client = session['client']
    assert session['url'].startswith('ws://127.0.0.1:')
    assert client.ws.subprotocol == SUBPROTOCOL
    assert {'parameters', 'parametersSubscribe'} <= set(client.server_info['capabilities'])
    assert result.exit_codes['foxglove_server'] == 0
    schemas = {t: client.channels[t]['schemaName'] for t in ROS_TOPICS}
    assert schemas == {'/received_power': 'std_msgs/msg/Float64', '/joint_states': 'sensor_msgs/msg/JointState',
                       '/effort_controller/commands': 'std_msgs/msg/Float64MultiArray',
                       '/signal_source/direction': 'geometry_msgs/msg/Vector3Stamped',
                       '/es_controller/mode': 'std_msgs/msg/String',
                       '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray'}


def test_live_messages_decode_per_their_advertised_schemas(foxglove_run):
    _result, session = foxglove_run
    client = session['client']
    decoders = {t: ros_decoder(client.channels[t]) for t in ROS_TOPICS}
    decoded = {t: [decoders[t](raw) for raw in client.messages[t]] for t in ROS_TOPICS if client.messages[t]}
    for topic in ('/received_power', '/joint_states', '/effort_controller/commands', '/signal_source/direction',
                  '/diagnostics'):
        assert decoded.get(topic), f'nothing received on {topic}'
    assert all(math.isfinite(m.data) for m in decoded['/received_power'])
    assert all(list(m.name) == ['tilt', 'azimuth'] and len(m.position) == 2 for m in decoded['/joint_states'])
    assert all(len(m.data) == 2 for m in decoded['/effort_controller/commands'])
    src = decoded['/signal_source/direction'][-1].vector
    source = np.array([src.x, src.y, src.z])
    assert math.isclose(np.linalg.norm(source), 1.0, rel_tol=1e-9)
    names = {s.name for m in decoded['/diagnostics'] for s in m.status}
    assert any('plant_simulator' in n for n in names) and any('es_controller' in n for n in names)
    # the scene (protobuf): the dish's normal and the boresight arrow agree, the source arrow is the source
    decode_scene = protobuf_decoder(client.channels['/antenna_es/scene'])
    scenes = [decode_scene(raw) for raw in client.messages['/antenna_es/scene']]
    assert scenes
    last = {e.id: e for e in scenes[-1].entities}
    assert set(last) == {'dish', 'boresight', 'beam_cone', 'source'}
    assert all(e.frame_id == 'base' for e in last.values())

    def quat(pose):
        return pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w
    normal = rotate(quat(last['dish'].cylinders[0].pose), [0, 0, 1])
    np.testing.assert_allclose(rotate(quat(last['boresight'].arrows[0].pose), [1, 0, 0]), normal, atol=1e-6)
    np.testing.assert_allclose(rotate(quat(last['beam_cone'].cylinders[0].pose), [0, 0, 1]), normal, atol=1e-6)
    assert last['beam_cone'].cylinders[0].bottom_scale == 0.0                  # a cone, apex at the dish
    np.testing.assert_allclose(rotate(quat(last['source'].arrows[0].pose), [1, 0, 0]), source, atol=1e-6)
    # the pointing error (Vector3Stamped: rad, deg, θ3dB): the angle between a joint state's boresight and
    # the source, that joint state being the one of the same stamp
    errors = [ros_decoder(client.channels['/antenna_es/pointing_error'])(raw)
              for raw in client.messages['/antenna_es/pointing_error']]
    joints = {(m.header.stamp.sec, m.header.stamp.nanosec): np.array(m.position) for m in decoded['/joint_states']}
    matched = [e for e in errors if (e.header.stamp.sec, e.header.stamp.nanosec) in joints]
    assert matched
    for e in matched:
        b = boresight(joints[(e.header.stamp.sec, e.header.stamp.nanosec)])
        want = math.acos(np.clip(np.dot(b, source), -1, 1))
        assert math.isclose(e.vector.x, want, abs_tol=1e-6)
        assert math.isclose(e.vector.y, math.degrees(e.vector.x))
        assert math.isclose(e.vector.x / e.vector.z, math.radians(1.46), rel_tol=1e-9)     # the scenario's θ3dB


def test_parameter_panel_sets_through_the_controller_and_shows_its_refusal(foxglove_run):
    _result, session = foxglove_run
    client = session['client']
    assert {'/es_controller.k1', '/es_controller.k2', '/es_controller.epsilon'} <= set(session['all'])
    before = session['k1_before']
    assert session['accepted'] == [{'name': '/es_controller.k1', 'type': 'float64', 'value': before + 0.25}]
    # refused: the value in force is unchanged, and the controller's reason comes as an error status
    assert session['refused'] == [{'name': '/es_controller.k1', 'type': 'float64', 'value': before + 0.25}]
    # the change reached the panel's subscription too (the controller's /parameter_events)
    assert {'name': '/es_controller.k1', 'type': 'float64', 'value': before + 0.25} in client.updates
    errors = [s['message'] for s in client.statuses if s['level'] == 2]
    assert len(errors) == 1
    assert "es_controller refused k1 = -1.0: parameter 'k1' = -1.0 is not allowed; it must be" in errors[0]
    assert '>= 0' in errors[0]


def test_bag_carries_the_scene_as_a_marker_array_that_rosbags_decodes(foxglove_run):
    from rosbags.highlevel import AnyReader
    result, _session = foxglove_run
    assert all(result.topic_counts.get(t) == round(DURATION * 10) for t in BAG_TOPICS), result.topic_counts
    with AnyReader([Path(result.out)]) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert conns['/antenna_es/markers'].msgtype == 'visualization_msgs/msg/MarkerArray'
        joints = {}
        for c, _t, raw in reader.messages(connections=[conns['/joint_states']]):
            m = reader.deserialize(raw, c.msgtype)
            joints[(m.header.stamp.sec, m.header.stamp.nanosec)] = np.array(m.position)
        arrays = [reader.deserialize(raw, c.msgtype)
                  for c, _t, raw in reader.messages(connections=[conns['/antenna_es/markers']])]
        errors = [reader.deserialize(raw, c.msgtype)
                  for c, _t, raw in reader.messages(connections=[conns['/antenna_es/pointing_error']])]
        src = [reader.deserialize(raw, c.msgtype).vector
               for c, _t, raw in reader.messages(connections=[conns['/signal_source/direction']])][-1]
    stamps = [a.markers[0].header.stamp.sec + a.markers[0].header.stamp.nanosec * 1e-9 for a in arrays]
    np.testing.assert_allclose(stamps, np.arange(len(arrays)) * 0.1, atol=1e-9)      # 10 Hz of sim time
    for a in arrays:
        kinds = {m.id: m.type for m in a.markers}
        assert kinds == {0: 3, 1: 0, 2: 11, 3: 0}            # CYLINDER dish, ARROWs, TRIANGLE_LIST cone
        assert all(m.ns == 'antenna_es' and m.header.frame_id == 'base' for m in a.markers)
        stamp = a.markers[0].header.stamp
        b = boresight(joints[(stamp.sec, stamp.nanosec)])   # the joint state of that stamp
        arrow = a.markers[1].pose.orientation
        np.testing.assert_allclose(rotate((arrow.x, arrow.y, arrow.z, arrow.w), [1, 0, 0]), b, atol=1e-9)
        assert len(a.markers[2].points) % 3 == 0 and a.markers[2].points
    # the pointing error beside them, same stamps, the angle between that boresight and the source
    assert [e.header.stamp for e in errors] == [a.markers[0].header.stamp for a in arrays]
    for e in errors:
        b = boresight(joints[(e.header.stamp.sec, e.header.stamp.nanosec)])
        assert math.isclose(e.vector.x, math.acos(np.clip(np.dot(b, [src.x, src.y, src.z]), -1, 1)), abs_tol=1e-6)


@pytest.mark.parametrize('args, words', [
    (['-p', 'port:=70000'], "parameter 'port' = 70000 is not allowed; it must be a finite integer in [0, 65535]"),
    (['-p', 'host:=no.such.host.invalid'], 'cannot serve on no.such.host.invalid:'),
    (None, 'Address already in use'),                  # the port of a listening socket
])
def test_server_that_cannot_serve_says_why_and_exits_2(graph, args, words):
    import socket
    with socket.socket() as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen()
        node = graph.add('foxglove_server', args or ['-p', f'port:={busy.getsockname()[1]}'])
        node.start()
        wait_for(lambda: node.poll() is not None, WAIT, 'foxglove_server to exit')
    errors = [ln for ln in node.output().splitlines() if ln.startswith('error:')]
    assert node.returncode == 2 and len(errors) == 1 and words in errors[0], node.output()


def test_layout_file_is_the_one_the_sdk_builds_and_uses_only_served_and_recorded_topics():
    from antenna_es.nodes.foxglove_server import ERROR_TOPIC, SCENE_TOPIC, TOPICS
    from antenna_es.sil import RECORD_TOPICS
    from antenna_es.viz.layout import layout_json, topics_used
    text = (Path(__file__).resolve().parents[1] / 'config' / 'foxglove' / 'antenna_es.json').read_text()
    assert text == layout_json(), 'regenerate: python -m antenna_es.viz.layout > config/foxglove/antenna_es.json'
    data = json.loads(text)
    assert data['version'] == 1 and data['content']['type'] == 'split'
    live = set(TOPICS) | {ERROR_TOPIC, SCENE_TOPIC}
    # each source lacks just the other's 3D topic (antenna-es run records /es_controller/mode)
    assert topics_used() - live == {'/antenna_es/markers'}
    assert topics_used() - set(RECORD_TOPICS) == {'/antenna_es/scene'}


def test_layout_plots_resolve_on_live_and_recorded_messages(foxglove_run):
    from rosbags.highlevel import AnyReader

    from antenna_es.viz.layout import PLOTTED
    result, session = foxglove_run
    client = session['client']
    paths = [path for _title, series in PLOTTED for path, _label in series]
    with AnyReader([Path(result.out)]) as reader:
        conns = {c.topic: c for c in reader.connections}
        for path in paths:
            topic = path[:path.index('.')]
            live = ros_decoder(client.channels[topic])(client.messages[topic][-1])
            c, _t, raw = next(reader.messages(connections=[conns[topic]]))
            for msg in (live, reader.deserialize(raw, c.msgtype)):
                assert math.isfinite(float(field(msg, path))), path


def test_run_with_a_busy_foxglove_port_fails_with_the_servers_reason(tmp_path):
    import socket
    import subprocess
    import sys
    with socket.socket() as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen()
        port = busy.getsockname()[1]
        res = subprocess.run([sys.executable, '-m', 'antenna_es.cli', 'run', '--duration', '1', '--no-record',
                              '--foxglove', str(port)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert res.returncode == 2, res.stderr[-3000:]
    assert 'foxglove_server rejected its parameters (exit 2)' in res.stderr
    assert f'cannot serve on 127.0.0.1:{port}' in res.stderr and 'Address already in use' in res.stderr
    assert 'Traceback' not in res.stderr
