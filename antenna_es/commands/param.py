"""``antenna-es param``: list, get, set, describe, dump and load a live node's parameters, with the
semantics and output of ``ros2 param`` (ros2cli's ros2param), through the standard parameter services."""
from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path
from typing import Any

import yaml

from antenna_es.commands._common import positive_float
from antenna_es.commands._param_client import ParamClient, ParamError

EXAMPLES = """examples:
  antenna-es param list es_controller                 # its parameter names (--param-type: with types)
  antenna-es param list                               # every node's, node by node
  antenna-es param get es_controller k1               # Double value is: 0.2
  antenna-es param set es_controller k1 0.4           # Set parameter successful
  antenna-es param set es_controller max_torque '[2.0, 2.0]'
  antenna-es param describe es_controller k1 epsilon  # type, meaning, range, read-only
  antenna-es param dump es_controller > tuned.yaml    # the ros__parameters YAML of every value
  antenna-es param load es_controller tuned.yaml      # set them again (read-only ones left as they are)
  es_controller --ros-args --params-file tuned.yaml   # or start a controller with them

The node is found in $ROS_DOMAIN_ID's domain (0 when unset): `antenna-es run` prints the domain it runs in;
give it with ROS_DOMAIN_ID=N antenna-es run ... to know it beforehand.  A value is read as YAML, as
ros2 param reads it (0.4, 2, true, '[1.0, 2.0]', sincos).  A value the node refuses: its reason on
one `error:` line, exit code 2; so is a node not found within --timeout.  docs/nodes.md, "antenna-es param".
"""

#: ros2param's names of the parameter types (ros2param.api.get_parameter_type_string)
TYPE_NAMES = {0: 'not set', 1: 'boolean', 2: 'integer', 3: 'double', 4: 'string', 5: 'byte array',
              6: 'boolean array', 7: 'integer array', 8: 'double array', 9: 'string array'}
#: ``ros2 param get``'s label of each type
GET_LABELS = {1: 'Boolean value is:', 2: 'Integer value is:', 3: 'Double value is:', 4: 'String value is:',
              5: 'Byte values are:', 6: 'Boolean values are:', 7: 'Integer values are:',
              8: 'Double values are:', 9: 'String values are:'}


def register(sub) -> None:
    p = sub.add_parser('param', help="a live node's parameters: list, get, set, describe, dump, load (as ros2 param)",
                       description="Read and change a running node's parameters through the standard parameter "
                       'services (rcl_interfaces ListParameters, GetParameters, SetParameters, '
                       'DescribeParameters), with the semantics and output of `ros2 param`, for set-ups without '
                       'ros2cli.  Works with any ROS 2 node, not only antenna_es\'s.',
                       epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = p.add_subparsers(dest='verb', metavar='VERB', required=True, parser_class=type(p))

    def verb(name: str, help_text: str, node_optional: bool = False) -> argparse.ArgumentParser:
        v = verbs.add_parser(name, help=help_text, description=help_text, epilog=EXAMPLES,
                             formatter_class=argparse.RawDescriptionHelpFormatter)
        v.add_argument('node', nargs='?' if node_optional else None, metavar='NODE',
                       help='node name, e.g. es_controller or /ns/es_controller' + (' (default: every node)'
                                                                                   if node_optional else ''))
        v.add_argument('--timeout', type=positive_float, default=5.0, metavar='S',
                       help='longest wait for the node to be found and for each answer, s (default 5)')
        return v

    v = verb('list', 'list the parameter names of a node (or of every node)', node_optional=True)
    v.add_argument('--filter', metavar='REGEX', help='only names matching this regular expression (re.match)')
    v.add_argument('--param-prefixes', nargs='+', default=[], metavar='PREFIX',
                   help='only parameters with these prefixes (e.g. power receiver)')
    v.add_argument('--param-type', action='store_true', help='print each type beside the name')
    v.add_argument('--include-hidden-nodes', action='store_true',
                   help='without NODE: hidden nodes (_name) too (a NODE given is found hidden or not)')
    v.set_defaults(func=cmd_list)
    v = verb('get', "print one parameter's value and type")
    v.add_argument('name', metavar='PARAM', help='parameter name, e.g. k1 or power.noise_std')
    v.add_argument('--hide-type', action='store_true', help='print the value only')
    v.set_defaults(func=cmd_get)
    v = verb('set', 'set one parameter; a refused value prints the node\'s reason and exits 2')
    v.add_argument('name', metavar='PARAM', help='parameter name')
    v.add_argument('value', metavar='VALUE', help="value, read as YAML: 0.4, 3, true, sincos, '[1.0, 2.0]'")
    v.set_defaults(func=cmd_set)
    v = verb('describe', 'print the type, meaning and constraints of parameters')
    v.add_argument('names', nargs='+', metavar='PARAM', help='parameter names')
    v.set_defaults(func=cmd_describe)
    v = verb('dump', 'print every parameter as a ros__parameters YAML file (for load and --params-file)')
    v.set_defaults(func=cmd_dump)
    v = verb('load', 'set the parameters of a ros__parameters YAML file (as written by dump or antenna-es tune)')
    v.add_argument('file', type=Path, metavar='FILE', help='parameter file')
    v.add_argument('--no-use-wildcard', action='store_true',
                   help="do not load the parameters under '/**' (and other wildcard node names) in the file")
    v.set_defaults(func=cmd_load)


def to_python(value: Any) -> Any:
    """A ``ParameterValue`` as a plain Python value (lists for arrays; None when not set)."""
    from rclpy.parameter import parameter_value_to_python
    out = parameter_value_to_python(value)
    return [v for v in out] if isinstance(out, (list, tuple)) or hasattr(out, 'tolist') else out


def nested(values: dict[str, Any]) -> dict[str, Any]:
    """``{'power.model': x}`` → ``{'power': {'model': x}}`` (ros2param's dump; ``.`` separates)."""
    out: dict[str, Any] = {}
    for name, value in values.items():
        *parents, leaf = name.split('.')
        d = out
        for part in parents:
            d = d.setdefault(part, {})
        d[leaf] = value
    return out


def node_pattern(key: str) -> re.Pattern:
    """The node names a params-file key applies to, as rcl reads them: a leading ``/`` optional,
    ``*`` one name token, ``**`` any number of them (``/**``: every node)."""
    tokens = (key if key.startswith('/') else '/' + key).split('/')[1:]
    parts = ['(/[^/]+)*' if t == '**' else '/[^/]+' if t == '*' else '/' + re.escape(t) for t in tokens]
    return re.compile(''.join(parts))


def file_keys(data: Any, path: Path, node: str, use_wildcard: bool) -> list[str]:
    """The keys of params file ``data`` that apply to ``node``: wildcards first, so the node's own win."""
    if not isinstance(data, dict) or not data or \
            not all(isinstance(v, dict) and 'ros__parameters' in v for v in data.values()):
        raise ParamError(f'{path} is not a ROS parameter file: expected NODE: {{ros__parameters: {{NAME: VALUE}}}} '
                         'for each node (as antenna-es param dump writes)')
    keys = [k for k in map(str, data) if (use_wildcard or '*' not in k) and node_pattern(k).fullmatch(node)]
    if not keys:
        raise ParamError(f'{path} has no parameters for {node}: it has them for {", ".join(map(str, data))}'
                         + ('' if use_wildcard else ' (wildcards left out: --no-use-wildcard)'))
    return sorted(keys, key=lambda k: '*' not in k)


def file_parameters(data: dict, keys: list[str], path: Path) -> dict[str, Any]:
    """``rcl_interfaces/msg/Parameter`` of each value under ``keys`` (later keys win), typed from the YAML
    value as rcl types a params file (rclpy's parameter_dict_from_yaml_file re-reads ``str(value)``,
    so ``.inf`` would become the string 'inf')."""
    flat: dict[str, Any] = {}

    def walk(prefix: str, tree: dict) -> None:
        for name, value in tree.items():
            if isinstance(value, dict):
                walk(f'{prefix}{name}.', value)
            else:
                flat[f'{prefix}{name}'] = value
    for key in keys:
        walk('', data[key]['ros__parameters'] or {})
    return {name: parameter_msg(name, value, str(path)) for name, value in flat.items()}


def parameter_msg(name: str, value: Any, where: str) -> Any:
    """``rcl_interfaces/msg/Parameter`` of a YAML value; a number list with a float is a double array."""
    from rclpy.parameter import Parameter
    if isinstance(value, list) and value and _numbers(value) and any(isinstance(v, float) for v in value):
        value = [float(v) for v in value]        # [1, 2.5]: rcl reads a double array too
    try:
        if value is None or value == []:
            raise TypeError('no value' if value is None else 'an empty list has no element type')
        return Parameter(name, value=value).to_parameter_msg()
    except (TypeError, ValueError) as exc:
        raise ParamError(f'{where}: parameter {name!r} = {value!r} cannot be a ROS parameter ({exc}); '
                         'allowed: a bool, integer, double, string or a list of one of these') from None


def _numbers(values: list) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b or (isinstance(a, (int, float)) and isinstance(b, (int, float))
                                             and not isinstance(a, bool) and not isinstance(b, bool) and a == b)


def _open(args: argparse.Namespace) -> ParamClient:
    return ParamClient(args.timeout)


def cmd_list(args: argparse.Namespace) -> int:
    try:
        regex = re.compile(args.filter) if args.filter is not None else None
    except re.error as exc:
        raise ParamError(f'--filter {args.filter!r} is not a regular expression: {exc}') from None
    with _open(args) as client:
        if args.node:
            nodes = [client.wait_for_node(args.node)]
        else:
            nodes = client.wait_for_graph(args.include_hidden_nodes)
            if not nodes:
                raise ParamError(f'no nodes found in ROS domain {client.domain} within {args.timeout:g} s; '
                                 'is a graph running, with this ROS_DOMAIN_ID?')
        for node in nodes:
            names = client.list(node, args.param_prefixes)
            names = [n for n in names if regex is None or regex.match(n)]
            if not args.node and names:
                print(f'{node}:')
            types = {}
            if args.param_type and names:
                types = {n: TYPE_NAMES.get(d.type, str(d.type)) for n, d in client.describe(node, names).items()}
            for name in names:
                print(f'  {name} (type: {types.get(name, "not set")})' if args.param_type else f'  {name}')
    return 0


def cmd_get(args: argparse.Namespace) -> int:
    with _open(args) as client:
        node = client.wait_for_node(args.node)
        value = client.get(node, [args.name]).get(args.name)
    if value is None:
        raise ParamError(f"Parameter not set: {node} has no parameter {args.name!r} with a value "
                         f'(antenna-es param list {node} lists them)')
    if value.type not in GET_LABELS:
        print('Parameter not set.')
        return 0
    shown = to_python(value)
    print(shown if args.hide_type else f'{GET_LABELS[value.type]} {shown}')
    return 0


def cmd_set(args: argparse.Namespace) -> int:
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rclpy.parameter import get_parameter_value
    try:
        value = get_parameter_value(string_value=args.value)    # ros2 param set's reading of VALUE
        listed = yaml.safe_load(args.value) if value.type == ParameterType.PARAMETER_STRING else None
    except yaml.YAMLError:                                       # not YAML at all ('@x'): the string itself
        value, listed = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=args.value), None
    if isinstance(listed, list) and listed and _numbers(listed):  # '[2.0, 3]': a double array, as in a file
        value = parameter_msg(args.name, listed, 'VALUE').value
    with _open(args) as client:
        node = client.wait_for_node(args.node)
        result = client.set(node, [Parameter(name=args.name, value=value)])[0]
        reason = result.reason
        if not result.successful and args.name not in client.list(node):   # rclpy's reason names no name
            reason = f'{node} has no parameter {args.name!r} (antenna-es param list {node} lists them)'
    if not result.successful:
        raise ParamError('Setting parameter failed' + (f': {reason}' if reason else ''))
    print('Set parameter successful' + (f': {result.reason}' if result.reason else ''))
    return 0


def cmd_describe(args: argparse.Namespace) -> int:
    with _open(args) as client:
        node = client.wait_for_node(args.node)
        found = client.describe(node, list(args.names))
    missing = [n for n in args.names if n not in found]
    for name in args.names:
        d = found.get(name)
        if d is None:
            continue
        print('Parameter name:', d.name)
        print('  Type:', TYPE_NAMES.get(d.type, str(d.type)))
        if d.description:
            print('  Description:', d.description)
        print('  Constraints:')
        if d.read_only:
            print('    Read only: true')
        ranges = list(d.floating_point_range) + list(d.integer_range)
        if ranges:
            print('    Min value:', ranges[0].from_value)
            print('    Max value:', ranges[0].to_value)
            if ranges[0].step:
                print('    Step:', ranges[0].step)
        if d.additional_constraints:
            print('    Additional constraints:', d.additional_constraints)
    if missing:
        raise ParamError(f'{node} has no parameter {", ".join(map(repr, missing))} '
                         f'(antenna-es param list {node} lists them)')
    return 0


def cmd_dump(args: argparse.Namespace) -> int:
    with _open(args) as client:
        node = client.wait_for_node(args.node)
        names = client.list(node)
        values = client.get(node, names)
    plain = {n: to_python(values[n]) for n in names if n in values and values[n].type in GET_LABELS}
    for name in names:
        if name not in plain:                    # a params file cannot say "no value"
            print(f'note: {node} parameter {name!r} has no value; left out', file=sys.stderr)
    print(yaml.dump({node: {'ros__parameters': nested(plain)}}, default_flow_style=False))
    return 0


def cmd_load(args: argparse.Namespace) -> int:
    try:
        data = yaml.safe_load(args.file.read_text())
    except yaml.YAMLError as exc:
        raise ParamError(f'{args.file} is not YAML: {exc}') from None
    with _open(args) as client:
        node = client.wait_for_node(args.node)
        keys = file_keys(data, args.file, node, not args.no_use_wildcard)
        params = list(file_parameters(data, keys, args.file).values())
        names = [p.name for p in params]
        described = client.describe(node, names)
        current = client.get(node, [n for n in names if n in described])
        send, refused = [], 0
        for p in params:
            d, now = described.get(p.name), current.get(p.name)
            # read-only and as the file has it: nothing to set (a dump holds every read-only parameter)
            if d is not None and d.read_only and now is not None and _same(to_python(now), to_python(p.value)):
                print(f'Set parameter {p.name} skipped: read-only, already {to_python(now)!r}')
                continue
            send.append(p)
        for p, result in zip(send, client.set(node, send) if send else []):
            msg = f'Set parameter {p.name} ' + ('successful' if result.successful else 'failed')
            msg += f': {result.reason}' if result.reason else ''
            print(msg, file=sys.stdout if result.successful else sys.stderr)
            refused += not result.successful
    if refused:
        raise ParamError(f'{node} refused {refused} of the {len(params)} parameters of {args.file} (reasons above)')
    return 0
