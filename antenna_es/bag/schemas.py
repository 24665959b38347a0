"""Message definitions, type hashes and QoS text, as rosbag2 (Jazzy) stores them.

No rclpy import: the installed interface files are found through the ament
index (``$AMENT_PREFIX_PATH``, then ``sys.prefix``), ``share/<pkg>/msg/<Type>.msg``
for the text and ``share/<pkg>/msg/<Type>.json`` for the RIHS01 type hash.

The full definition text follows ``rosbag2_cpp::LocalMessageDefinitionSource``:
the main ``.msg`` text, then for every dependency (depth first, each type once,
the direct dependencies of one type in sorted order) a newline, a line of 80
``=``, a line ``MSG: pkg/Type`` and that type's text.
"""
from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from antenna_es.bag.errors import BagError

__all__ = ['PRIMITIVE_TYPES', 'QosDict', 'dump_yaml', 'find_interface_file', 'full_msg_definition', 'normalize_qos',
           'qos_profiles_yaml', 'split_type_name', 'type_hash']

PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring', 'time', 'duration'})

# A field line's type: at the start of the text or of a line, optional array suffix.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_TYPE_NAME = re.compile(r'^([a-zA-Z0-9_]+)/(?:msg/)?([a-zA-Z0-9_]+)$')
DELIMITER = '=' * 80 + '\n'

#: One offered QoS profile as rosbag2 writes it in metadata version 9.
QosDict = dict[str, Any]


def split_type_name(msgtype: str) -> tuple[str, str]:
    """``'sensor_msgs/msg/JointState'`` (or ``sensor_msgs/JointState``) -> ``('sensor_msgs', 'JointState')``."""
    match = _TYPE_NAME.match(msgtype)
    if not match:
        raise BagError(f'{msgtype!r} is not a message type name (expected pkg/msg/Type)')
    return match.group(1), match.group(2)


def _share_dirs() -> list[Path]:
    dirs: list[Path] = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / 'share')
    dirs.append(Path(sys.prefix) / 'share')
    seen: set[Path] = set()
    return [d for d in dirs if not (d in seen or seen.add(d))]


def find_interface_file(msgtype: str, suffix: str) -> Path:
    """Path of the installed ``share/<pkg>/msg/<Type><suffix>`` (``.msg``, ``.json``).

    Raises :class:`BagError` naming the type and the searched directories when absent.
    """
    pkg, name = split_type_name(msgtype)
    dirs = _share_dirs()
    for share in dirs:
        cand = share / pkg / 'msg' / f'{name}{suffix}'
        if cand.is_file():
            return cand
    raise BagError(f'no {name}{suffix} for message type {msgtype!r} under '
                   f'{", ".join(str(d / pkg / "msg") for d in dirs)} (is the package installed?)')


@functools.lru_cache(maxsize=None)
def _msg_text(pkg: str, name: str) -> str:
    return find_interface_file(f'{pkg}/msg/{name}', '.msg').read_text()


def _dependencies(text: str, package: str) -> list[str]:
    deps: set[str] = set()
    for match in _FIELD_TYPE.finditer(text):
        typ = match.group(1)
        if typ in PRIMITIVE_TYPES:
            continue
        deps.add(typ if '/' in typ else f'{package}/{typ}')
    return sorted(deps)


@functools.lru_cache(maxsize=None)
def full_msg_definition(msgtype: str) -> str:
    """The ``ros2msg`` schema text of ``msgtype`` with all its dependencies.

    Exactly what ``ros2 bag record`` (Jazzy, MCAP storage) stores as schema data.
    """
    pkg, name = split_type_name(msgtype)
    seen: set[str] = set()

    def append(dep_pkg: str, dep_name: str) -> str:
        text = _msg_text(dep_pkg, dep_name)
        out = text
        for dep in _dependencies(text, dep_pkg):
            if dep in seen:
                continue
            seen.add(dep)
            sub_pkg, sub_name = split_type_name(dep)
            out += '\n' + DELIMITER + f'MSG: {sub_pkg}/{sub_name}\n' + append(sub_pkg, sub_name)
        return out

    return append(pkg, name)


@functools.lru_cache(maxsize=None)
def type_hash(msgtype: str) -> str:
    """The RIHS01 type description hash of ``msgtype`` (``RIHS01_<64 hex>``)."""
    pkg, name = split_type_name(msgtype)
    path = find_interface_file(msgtype, '.json')
    try:
        doc = json.loads(path.read_text())
        for entry in doc['type_hashes']:
            if entry['type_name'] == f'{pkg}/msg/{name}':
                return str(entry['hash_string'])
    except (ValueError, KeyError, TypeError) as exc:
        raise BagError(f'{path}: cannot read the type hash of {msgtype!r}: {exc}') from None
    raise BagError(f'{path}: no type hash for {msgtype!r}')


def _duration(value: Any) -> dict[str, int]:
    if isinstance(value, Mapping):
        return {'sec': int(value['sec']), 'nsec': int(value['nsec'])}
    ns = int(value)
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def normalize_qos(profile: Mapping[str, Any]) -> QosDict:
    """One offered profile in rosbag2's v9 layout (policy names lower case, durations sec/nsec).

    ``profile`` keys: history, depth, reliability, durability, deadline, lifespan,
    liveliness, liveliness_lease_duration (ns or {sec, nsec}),
    avoid_ros_namespace_conventions.  Missing keys get rosbag2's defaults.
    """
    def name(key: str, default: str) -> str:
        return str(profile.get(key, default)).lower()
    return {
        'history': name('history', 'unknown'),
        'depth': int(profile.get('depth', 0)),
        'reliability': name('reliability', 'reliable'),
        'durability': name('durability', 'volatile'),
        'deadline': _duration(profile.get('deadline', 0)),
        'lifespan': _duration(profile.get('lifespan', 0)),
        'liveliness': name('liveliness', 'automatic'),
        'liveliness_lease_duration': _duration(profile.get('liveliness_lease_duration', 0)),
        'avoid_ros_namespace_conventions': bool(profile.get('avoid_ros_namespace_conventions', False)),
    }


def qos_profiles_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """The offered QoS profiles as the YAML string rosbag2 puts in MCAP channel metadata."""
    if not profiles:
        return ''
    return dump_yaml([normalize_qos(p) for p in profiles]).strip()


class _Dumper(yaml.SafeDumper):
    """Block YAML with sequences indented under their key, as yaml-cpp (rosbag2) writes it."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)


def dump_yaml(data: Any) -> str:
    """``data`` as rosbag2-style block YAML (key order kept)."""
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False, allow_unicode=True)
