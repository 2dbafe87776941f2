"""
The parameter tables of docs/ros.md, generated from the parameter specs; do not edit them there.

Each table is the block ``<!-- NAME:start -->`` ... ``<!-- NAME:end -->`` of docs/ros.md
(:data:`BLOCKS`): the configuration (:func:`~crane_adaptive.core.config.parameter_specs`, one
row per parameter: its type, default, allowed values, what a change at run time does and its
doc), the nodes' own parameters (:class:`~.parameters.NodeParameter`), and what each
``at_run_time`` declaration does with the parameters that declare it. ``python -m
crane_adaptive.nodes.parameter_docs docs/ros.md`` rewrites the blocks; test_parameter_spec.py
fails when they are stale.
"""

import argparse
import math
from pathlib import Path
import re
import sys
from typing import Callable, Sequence

from .parameters import NodeParameter
from ..core.config import (
    ANY_LENGTH, INTEGER, LIST, parameter_specs, ParameterSpec, RUN_TIME_EFFECTS, section_of)


def _cell(text: str) -> str:
    """Return ``text`` for a Markdown table cell: pipes escaped."""
    return text.replace('|', '\\|')


def _value(value) -> str:
    """Format a default: numbers as :g, a list in brackets, a string in backticks."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (int, float)):
        return f'{value:g}'
    if isinstance(value, str):
        return f'`{value}`' if value else "`''`"
    return '[' + ', '.join(_value(item) for item in value) + ']'


def _type(declared) -> str:
    """Say the type of a spec or a node's parameter: 'integer', 'list of 4 floats' ..."""
    if declared.kind != LIST:
        return declared.kind
    length = getattr(declared, 'length', ANY_LENGTH)
    return 'list of floats' if length == ANY_LENGTH else f'list of {length} floats'


def _allowed(declared) -> str:
    """Say what values a spec or a node's parameter takes (its bound, its choices)."""
    if declared.choices:
        return ', '.join(f'`{choice}`' for choice in declared.choices)
    bound = declared.bound
    if bound is None:
        return ''
    if declared.kind == INTEGER and not math.isfinite(bound.high):
        return f'≥ {bound.low:g}'
    if not (math.isfinite(bound.low) or math.isfinite(bound.high)):
        return 'any number'
    return bound.describe()


def _effects(at_run_time: Sequence[str]) -> str:
    return ', '.join(f'`{effect}`' for effect in at_run_time)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(_cell(cell) for cell in row) + ' |' for row in rows]
    return '\n'.join(lines)


def configuration_table(specs: Sequence[ParameterSpec] | None = None) -> str:
    """Return the table of every configuration parameter, in declaration order."""
    specs = parameter_specs() if specs is None else specs
    return _table(('parameter', 'type', 'default', 'allowed', 'at run time', 'meaning'),
                  [(f'`{spec.name}`', _type(spec), _value(spec.default), _allowed(spec),
                    _effects(spec.at_run_time), spec.doc) for spec in specs])


def node_parameters() -> dict[str, list[NodeParameter]]:
    """Return each node's own parameters, by node, in the order docs/ros.md lists them."""
    from .controller import controller_parameters
    from .plant import plant_parameters
    from .recorder import recorder_parameters
    from .reference import reference_parameters
    from .visualizer import visualizer_parameters

    return {'plant': plant_parameters(), 'reference': reference_parameters(),
            'controller': controller_parameters(), 'visualizer': visualizer_parameters(),
            'recorder': recorder_parameters()}


def own_table(parameters: Sequence[NodeParameter], node: str = '') -> str:
    """Return the table of a node's own parameters (with a node column if ``node``)."""
    rows = [((node,) if node else ()) + (
        f'`{parameter.name}`', _type(parameter), _value(parameter.default),
        _allowed(parameter), _effects(parameter.at_run_time), parameter.description)
        for parameter in parameters]
    header = ('parameter', 'type', 'default', 'allowed', 'at run time', 'meaning')
    return _table((('node',) if node else ()) + header, rows)


def nodes_table(nodes: dict[str, list[NodeParameter]]) -> str:
    """Return one table of several nodes' own parameters, a node column first."""
    tables = [own_table(parameters, node).splitlines() for node, parameters in nodes.items()]
    return '\n'.join(tables[0] + [line for table in tables[1:] for line in table[2:]])


def _grouped(names: Sequence[str], specs: Sequence[ParameterSpec]) -> list:
    """Name ``names`` shortly: ``section.*`` for a whole section, else its names."""
    every: dict = {}
    for spec in specs:
        every.setdefault(spec.section, []).append(spec.name)
    chosen: dict = {}
    for name in names:
        chosen.setdefault(section_of(name), []).append(name)
    parts = []
    for section, members in chosen.items():
        if members == every[section]:
            parts.append(f'`{section}.*`')
        else:
            parts.append('`' + ', '.join([members[0]] + [name.partition('.')[2]
                                                         for name in members[1:]]) + '`')
    return parts


def run_time_table(specs: Sequence[ParameterSpec] | None = None,
                   nodes: dict[str, list[NodeParameter]] | None = None) -> str:
    """Return what each at_run_time declaration does, with the parameters that declare it."""
    specs = parameter_specs() if specs is None else specs
    nodes = node_parameters() if nodes is None else nodes
    rows = []
    for effect, meaning in RUN_TIME_EFFECTS.items():
        parts = _grouped([spec.name for spec in specs if effect in spec.at_run_time], specs)
        for node, parameters in nodes.items():
            own = [parameter.name for parameter in parameters
                   if effect in parameter.at_run_time]
            if own:
                parts.append(f'{node} ' + ', '.join(f'`{name}`' for name in own))
        rows.append((f'`{effect}`', meaning, '; '.join(parts) or 'none'))
    return _table(('declared', 'what a change does', 'parameters'), rows)


def _own(*names: str) -> Callable[[], str]:
    def generate() -> str:
        nodes = node_parameters()
        if len(names) == 1:
            return own_table(nodes[names[0]])
        return nodes_table({name: nodes[name] for name in names})
    return generate


BLOCKS: dict[str, Callable[[], str]] = {
    'ros-parameters': configuration_table,
    'ros-node-parameters': _own('plant', 'reference', 'controller'),
    'ros-run-time': run_time_table,
    'ros-recorder-parameters': _own('recorder'),
    'ros-visualizer-parameters': _own('visualizer'),
}


def render(document: str) -> str:
    """Return ``document`` with every block of :data:`BLOCKS` generated anew."""
    for name, generate in BLOCKS.items():
        start, end = f'<!-- {name}:start -->', f'<!-- {name}:end -->'
        pattern = re.compile(re.escape(start) + '.*?' + re.escape(end), re.S)
        if not pattern.search(document):
            raise ValueError(f'no {start} ... {end} block')
        text = generate()
        document = pattern.sub(lambda _: f'{start}\n{text}\n{end}', document)
    return document


def main(argv: Sequence[str] | None = None) -> int:
    """Rewrite the parameter tables of a Markdown file (docs/ros.md) from the specs."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument('document', type=Path, nargs='?', default=Path('docs/ros.md'))
    arguments = parser.parse_args(argv)
    document = arguments.document.read_text(encoding='utf-8')
    try:
        rendered = render(document)
    except ValueError as error:
        print(f'{arguments.document}: {error}', file=sys.stderr)
        return 1
    arguments.document.write_text(rendered, encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
