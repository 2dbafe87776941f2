"""
One spec per parameter (core/config.py): its type, bound, doc and what a change at run time does.

The ROS descriptors are made from it (INTEGER with its range for an integer, read-only where
it says so), the parameter tables of docs/ros.md are generated from it, and no module keeps a
list of names or prefixes beside it.
"""

import dataclasses
import math
from pathlib import Path
import re

from crane_adaptive.core.config import (
    AdaptationParameters, BOOL, Bound, CHOICE, ConfigError, CraneConfig, FLOAT, INTEGER, KINDS,
    LIST, parameter_specs, READ_ONLY, RUN_TIME_EFFECTS, SECTIONS)
from crane_adaptive.nodes.parameter_docs import BLOCKS, configuration_table, render
from crane_adaptive.nodes.parameters import ROS_TYPES
from crane_adaptive.study.evaluate import ESTIMATOR_ONLY
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PYTHON_TYPES = {FLOAT: float, INTEGER: int, BOOL: bool, CHOICE: str, LIST: list}


def test_the_parameter_tables_of_ros_md_are_the_generated_ones():
    document = (ROOT / 'docs' / 'ros.md').read_text(encoding='utf-8')
    assert render(document) == document, (
        'docs/ros.md is stale: python -m crane_adaptive.nodes.parameter_docs docs/ros.md')
    for name in BLOCKS:
        assert f'<!-- {name}:start -->' in document


def test_a_changed_spec_changes_the_generated_table():
    specs = parameter_specs()
    changed = [dataclasses.replace(spec, doc='a new meaning') if spec.name == 'plant.wind_seed'
               else spec for spec in specs]
    assert configuration_table(changed) != configuration_table(specs)
    row = next(line for line in configuration_table(changed).splitlines()
               if '`plant.wind_seed`' in line)
    assert row.split(' | ')[1:3] == ['integer', '0'] and 'a new meaning' in row


def test_every_spec_declares_a_kind_its_default_and_annotation_have():
    for spec in parameter_specs():
        assert spec.kind in KINDS and set(spec.at_run_time) <= set(RUN_TIME_EFFECTS), spec
        assert type(spec.default) is PYTHON_TYPES[spec.kind], spec
        section, field = spec.name.split('.')
        annotation = {f.name: f.type for f in dataclasses.fields(SECTIONS[section])}[field]
        assert annotation is {LIST: tuple}.get(spec.kind, PYTHON_TYPES[spec.kind]), spec.name
    integers = {spec.name for spec in parameter_specs() if spec.kind == INTEGER}
    assert {'safety.runaway_periods', 'faults.noise_seed', 'plant.cable_links',
            'plant.wind_seed'} <= integers


def test_an_integer_takes_19_and_refuses_19_0_in_one_line(tmp_path):
    document = {'/**': {'ros__parameters': {'plant': {'cable_links': 19, 'wind_seed': 3}}}}
    path = tmp_path / 'links.yaml'
    path.write_text(yaml.safe_dump(document), encoding='utf-8')
    from crane_adaptive.core.config import load_config

    config = load_config(path)
    assert config.plant.cable_links == 19 and type(config.plant.wind_seed) is int
    assert CraneConfig.from_parameters(config.to_parameters()) == config
    with pytest.raises(ConfigError) as refused:
        CraneConfig.from_parameters({'plant.cable_links': 19.0})
    assert str(refused.value) == ('plant.cable_links = 19.0 must be an integer in [1, 100] '
                                  '(write 19)')


def test_the_estimator_only_parameters_come_from_the_spec():
    adaptation = {f'adaptation.{field.name}' for field in
                  dataclasses.fields(AdaptationParameters)}
    assert adaptation <= set(ESTIMATOR_ONLY)
    assert 'controller.window' in ESTIMATOR_ONLY and 'controller.gains' not in ESTIMATOR_ONLY


def test_no_module_keeps_a_list_of_parameter_name_prefixes():
    sections = '|'.join(SECTIONS)
    prefix = re.compile(rf"startswith\(\(?'({sections})\.")
    offenders = [f'{path.relative_to(ROOT)}:{number}'
                 for path in sorted((ROOT / 'crane_adaptive').rglob('*.py'))
                 for number, line in enumerate(path.read_text().splitlines(), 1)
                 if prefix.search(line)]
    assert offenders == []


def test_the_ros_descriptors_come_from_the_spec(ros_context):
    from crane_adaptive.nodes.parameters import NodeParameters
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    node = Node('spec_probe', context=ros_context)
    try:
        NodeParameters(node)
        for spec in parameter_specs():
            described = node.describe_parameter(spec.name)
            assert described.type == ROS_TYPES[spec.kind], spec.name
            assert described.read_only == (READ_ONLY in spec.at_run_time)
        links = node.describe_parameter('plant.cable_links').integer_range[0]
        assert (links.from_value, links.to_value) == (1, 100)
        runaway = node.describe_parameter('safety.runaway_periods').integer_range[0]
        assert runaway.from_value == 0 and runaway.to_value == 2 ** 63 - 1
        swing = node.describe_parameter('safety.swing_limit').floating_point_range[0]
        assert swing.from_value == math.nextafter(0.0, 1.0)
        assert node.get_parameter('plant.cable_links').type_ == Parameter.Type.INTEGER
        refused = node.set_parameters([Parameter('plant.cable_links', value=19.0),
                                       Parameter('plant.wind_seed', value=-1)])
        assert [result.successful for result in refused] == [False, False]
        (accepted,) = node.set_parameters([Parameter('plant.cable_links', value=19)])
        assert accepted.successful and node.get_parameter('plant.cable_links').value == 19
    finally:
        node.destroy_node()


def test_a_read_only_parameter_is_refused_at_run_time(ros_context, tmp_path):
    from crane_adaptive.nodes.recorder import RecorderNode
    from rclpy.parameter import Parameter

    recorder = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'run.mcap')),
        Parameter('topics', value=['joint_states'])])
    try:
        assert recorder.describe_parameter('output').read_only
        (refused,) = recorder.set_parameters([Parameter('output', value='elsewhere.mcap')])
        assert not refused.successful and 'read-only' in refused.reason
    finally:
        recorder.destroy_node()


def test_a_bound_of_an_integer_is_its_range():
    from crane_adaptive.nodes.parameters import integer_range

    assert (integer_range(Bound(low=0.0, high=10.0, low_inclusive=False)).from_value,
            integer_range(Bound(low=0.5, high=9.5)).to_value) == (1, 9)
