"""Recovery of cut-off MCAP files, and the ``antenna-es bag`` command's bad-input cases."""
from __future__ import annotations

import struct

import pytest

from antenna_es.bag import BagWriter
from antenna_es.bag.reader import BagReader
from antenna_es.bag.recover import recover, scan_mcap
from antenna_es.cli import main as cli


def _bag(path, n=2000, chunk_size=2048):
    with BagWriter(path, chunk_size=chunk_size, custom_data={'scenario': 'paper'}) as bag:
        bag.add_topic('/a', 'std_msgs/msg/Float64')
        bag.add_topic('/b', 'std_msgs/msg/Float64')
        for i in range(n):
            bag.write('/a', b'\x00\x01\x00\x00' + struct.pack('<d', i), 1000 + 2 * i, 999 + 2 * i)
            bag.write('/b', b'\x00\x01\x00\x00' + struct.pack('<d', -i), 1001 + 2 * i)
    return path / f'{path.name}_0.mcap'


def _complete_chunk_counts(mcap, cut):
    """Messages per channel in the chunk records that end at or before byte ``cut``."""
    from mcap.reader import make_reader
    with open(mcap, 'rb') as fh:
        summary = make_reader(fh).get_summary()
    counts = {'/a': 0, '/b': 0}
    topic = {cid: ch.topic for cid, ch in summary.channels.items()}
    with open(mcap, 'rb') as fh:
        data = fh.read()
    for chunk in summary.chunk_indexes:
        if chunk.chunk_start_offset + chunk.chunk_length <= cut:
            for cid, off in chunk.message_index_offsets.items():
                counts[topic[cid]] += struct.unpack_from('<I', data, off + 11)[0] // 16
    return counts


@pytest.mark.parametrize('fraction', [0.3, 0.77])
def test_recover_keeps_every_complete_chunk(tmp_path, fraction):
    from rosbags.rosbag2 import Reader
    path = tmp_path / 'cut'
    mcap = _bag(path)
    original = mcap.read_bytes()
    cut = int(len(original) * fraction)
    mcap.write_bytes(original[:cut])
    expected = _complete_chunk_counts_from(original, cut, tmp_path)
    assert 0 < sum(expected.values()) < 4000
    assert scan_mcap(mcap).counts == expected
    report = recover(path)
    assert report.counts == expected
    assert (path / 'cut_0.mcap.truncated').read_bytes() == original[:cut]      # original kept
    with Reader(path) as reader:                                                # independent reader
        got = {}
        for conn, _t, _raw in reader.messages():
            got[conn.topic] = got.get(conn.topic, 0) + 1
        assert got == {k: v for k, v in expected.items() if v}
    with BagReader(path) as bag:
        assert bag.custom_data == {'scenario': 'paper'}
        a = bag.read_series('/a')
        assert a['data'].tolist() == [float(i) for i in range(expected['/a'])]
        assert (a['log_time'] - a['publish_time']).tolist() == [1] * expected['/a']
    again = recover(path)                                                       # idempotent
    assert again.files[0].original is None and again.counts == expected


def _complete_chunk_counts_from(original, cut, tmp_path):
    full = tmp_path / 'full.mcap'
    full.write_bytes(original)
    return _complete_chunk_counts(full, cut)


def test_cli_recover_and_info(tmp_path, capsys):
    path = tmp_path / 'run'
    mcap = _bag(path, n=500)
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    assert cli(['bag', 'info', str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: ') and f'antenna-es bag recover {path}' in err[0]
    assert cli(['bag', 'recover', str(path)]) == 0
    out = capsys.readouterr().out
    assert 'original kept as' in out and str(path / 'run_0.mcap.truncated') in out
    assert cli(['bag', 'info', str(path)]) == 0
    out = capsys.readouterr().out
    assert 'Topic: /a | Type: std_msgs/msg/Float64' in out and 'scenario: paper' in out


@pytest.mark.parametrize('case', ['missing', 'not_a_bag', 'empty_file'])
@pytest.mark.parametrize('sub', ['info', 'recover'])
def test_cli_bad_input_is_one_error_line(tmp_path, capsys, case, sub):
    target = {'missing': tmp_path / 'nope', 'not_a_bag': tmp_path, 'empty_file': tmp_path / 'x.mcap'}[case]
    if case == 'empty_file':
        target.write_bytes(b'')
    assert cli(['bag', sub, str(target)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: ') and str(target) in lines[0]
    assert 'Traceback' not in captured.err
