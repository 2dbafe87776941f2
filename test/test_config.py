"""Configuration: defaults are the paper's, paper.yaml is a ROS 2 params file, bad values fail."""

import math

from crane_adaptive.core.config import (
    ConfigError, CraneConfig, default_config_path, load_config, parameter_names)
import pytest
import yaml


def write_params(tmp_path, parameters):
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': parameters}}))
    return path


def test_paper_yaml_is_a_ros2_params_file_holding_the_defaults():
    document = yaml.safe_load(default_config_path().read_text())
    assert list(document) == ['/**'] and list(document['/**']) == ['ros__parameters']
    assert load_config() == CraneConfig()


def test_defaults_are_the_papers_values(paper_config):
    assert paper_config.crane.theta == (4660.0, 800.0)                          # (4.33)
    assert (paper_config.crane.cable_length, paper_config.crane.gravity) == (1.0, 9.81)
    controller = paper_config.controller                                        # (4.36)
    assert controller.gains == (-16.0, -32.0, -24.0, -8.0)
    assert controller.initial_estimate == (0.5 * 4660.0, 0.1 * 800.0)
    assert (controller.filter_gain, controller.averaging_power, controller.window,
            controller.adaptation_gain) == (1.0, 1.0, 10.0, 1e4)
    disturbance = paper_config.disturbance                                      # (4.34)
    assert math.isclose(2 * math.pi * disturbance.frequency, 0.2 * math.pi)
    reference = paper_config.reference                                          # (4.35)
    assert math.isclose(2 * math.pi / reference.period, 0.05 * math.pi)


def test_parameters_round_trip_through_dotted_names(paper_config):
    parameters = paper_config.to_parameters()
    assert list(parameters) == parameter_names()
    assert CraneConfig.from_parameters(parameters) == paper_config


@pytest.mark.parametrize('name, value, expected', [
    ('crane.trolley_mass', -1.0, r'crane\.trolley_mass = -1\.0 is out of range: allowed \(0'),
    ('crane.payload_mass', 0.0, r'crane\.payload_mass = 0\.0 is out of range'),
    ('crane.cable_length', 0.0, r'crane\.cable_length = 0\.0 is out of range: allowed \(0, '),
    ('controller.window', -10.0, r'controller\.window = -10\.0 is out of range'),
    ('controller.averaging_power', 0.5,
     r'controller\.averaging_power = 0\.5 is out of range: allowed \[1, inf\)'),
    ('controller.gains', [16.0, 32.0, 24.0, 8.0], r'controller\.gains .*Hurwitz'),
    ('controller.gains', [-1.0, -2.0], r'controller\.gains must be a list of 4 numbers'),
    ('controller.adaptation_gain', float('nan'), r'controller\.adaptation_gain = nan'),
    ('controller.filter_gain', 'fast', r'controller\.filter_gain must be a number'),
    ('controller.initial_estimate', [1.0, -5.0],
     r'controller\.initial_estimate\[1\] = -5\.0 is out of range'),
    ('simulation.initial_state', [0.0, 0.0, 1.6, 0.0], r'simulation\.initial_state\[2\]'),
    ('simulation.rate', True, r'simulation\.rate must be a number'),
])
def test_invalid_values_are_rejected_naming_field_and_range(tmp_path, name, value, expected):
    section, key = name.split('.')
    with pytest.raises(ConfigError, match=expected):
        load_config(write_params(tmp_path, {section: {key: value}}))


def test_averaging_offset_must_cover_initial_time_power(tmp_path):
    path = write_params(tmp_path, {'controller': {
        'initial_time': 2.0, 'averaging_power': 2.0, 'averaging_offset': 3.0}})
    with pytest.raises(ConfigError, match=r'controller\.averaging_offset = 3\.0 .*\[4, inf\)'):
        load_config(path)
    changed = write_params(tmp_path, {'controller': {
        'initial_time': 2.0, 'averaging_power': 2.0, 'averaging_offset': 4.0}})
    assert load_config(changed).controller.averaging_offset == 4.0


def test_unknown_key_is_rejected_by_name(tmp_path):
    with pytest.raises(ConfigError, match=r"unknown parameter 'controller\.windw'"):
        load_config(write_params(tmp_path, {'controller': {'windw': 10.0}}))
    with pytest.raises(ConfigError, match=r"unknown parameter 'plant\.mass'"):
        load_config(write_params(tmp_path, {'plant': {'mass': 1.0}}))


def test_files_that_are_not_params_files_are_rejected(tmp_path):
    flat = tmp_path / 'flat.yaml'
    flat.write_text('controller:\n  window: 10.0\n')
    with pytest.raises(ConfigError, match='ros__parameters'):
        load_config(flat)
    broken = tmp_path / 'broken.yaml'
    broken.write_text('/**: {ros__parameters: [unclosed\n')
    with pytest.raises(ConfigError, match='invalid YAML'):
        load_config(broken)
    with pytest.raises(ConfigError, match='cannot read configuration'):
        load_config(tmp_path / 'missing.yaml')


def test_partial_file_keeps_defaults_for_the_rest(tmp_path):
    config = load_config(write_params(tmp_path, {'simulation': {'rate': 1000.0}}))
    assert config.simulation.rate == 1000.0
    assert config.controller == CraneConfig().controller


def test_numbers_in_exponent_notation_are_numbers_as_in_ros2(tmp_path):
    path = tmp_path / 'params.yaml'
    path.write_text('/**:\n  ros__parameters:\n    controller:\n      adaptation_gain: 1e4\n'
                    '      window: 1.5E+1\n    disturbance:\n      offset: -2.5e2\n')
    config = load_config(path)
    assert config.controller.adaptation_gain == 1e4
    assert config.controller.window == 15.0
    assert config.disturbance.offset == -250.0


@pytest.mark.parametrize('safety, message', [
    ({'theta_min': (0.0, 0.0)}, 'M_min > 0'),
    ({'theta_min': (100.0, 10.0), 'theta_max': (1e5, 5.0)}, 'must be below'),
    ({'swing_limit': 1.6}, 'safety.swing_limit'),
    ({'velocity_source': 'kalman'}, 'safety.velocity_source'),
])
def test_invalid_safety_settings_are_refused(safety, message):
    with pytest.raises(ConfigError, match=message):
        CraneConfig().with_parameters(safety=safety)
