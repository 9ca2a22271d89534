"""How a node's declared parameters read as text: for --help and the generated reference."""

import json
import textwrap


def value_text(value):
    """Return a parameter value as YAML and Markdown show it (JSON is valid YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(value_text(v) for v in value) + ']'
    text = repr(value)
    if isinstance(value, float) and 'e' in text and '.' not in text:
        # YAML 1.1 readers (PyYAML, rcl's) take 1e-06 for a string; 1.0e-06 is a float.
        mantissa, exponent = text.split('e')
        text = f'{mantissa}.0e{exponent}'
    return text


def type_name(value):
    """Return the ROS parameter type of a default: double, int, bool, string or an array."""
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, (list, tuple)):
        # An empty default is declared as a double array (node.declare_all).
        return (type_name(value[0]) if value else 'double') + '[]'
    return {int: 'int', float: 'double', str: 'string'}[type(value)]


def range_text(desc):
    """Return a descriptor's range or constraint, as text ('' for none)."""
    for ranges in (desc.floating_point_range, desc.integer_range):
        if ranges:
            r = ranges[0]
            return f'[{r.from_value:g}, {r.to_value:g}]'
    return desc.additional_constraints or ''


def usage(executable, node_name, summary, parameters):
    """Return the text of ``ros2 run dpend_ros EXECUTABLE --help``."""
    lines = [f'usage: ros2 run dpend_ros {executable} [--ros-args [-p NAME:=VALUE]... '
             '[--params-file FILE] [-r __ns:=/NAMESPACE]]', '', summary, '',
             f'parameters of {node_name} (ros2 param describe /{node_name} NAME says the '
             'same; docs/parameters.md has them all):']
    for name, (default, desc) in parameters.items():
        constraint = range_text(desc)
        head = f'  {name} ({type_name(default)}, default {value_text(default)}'
        head += f', {constraint})' if constraint else ')'
        if desc.read_only:
            head += ', read-only'
        lines.append(head)
        lines += textwrap.wrap(desc.description, 88, initial_indent='      ',
                               subsequent_indent='      ')
    return '\n'.join(lines) + '\n'
