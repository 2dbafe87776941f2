"""
The launch files compile and declare the documented arguments.

``launch_ros`` comes with the ROS 2 command line that ``make install`` puts in the venv (from
ROS2_TOOLS); test_documented_commands.py runs docs/ros.md's ``ros2 launch`` lines.
"""

import importlib.util
from pathlib import Path
import py_compile

import pytest

LAUNCH = Path(__file__).resolve().parents[1] / 'launch'
ARGUMENTS = {
    'crane_sim.launch.py': {'params_file': None, 'duration': '', 'controller_kind': 'adaptive',
                            'clock': 'lockstep', 'namespace': '', 'record': '',
                            'visualizer': 'true', 'foxglove_port': '0'},
    'crane_hw.launch.py': {'params_file': None, 'namespace': '',
                           'joints': 'trolley_joint,payload_swing_joint',
                           'joint_states_topic': '/joint_states',
                           'command_topic': '/effort_controller/commands'},
}


@pytest.mark.parametrize('name', sorted(ARGUMENTS))
def test_the_launch_file_compiles(name, tmp_path):
    py_compile.compile(str(LAUNCH / name), cfile=str(tmp_path / 'compiled.pyc'), doraise=True)


def _launch_description(name):
    assert importlib.util.find_spec('launch_ros') is not None, \
        'launch_ros is not installed: make install (ROS2_TOOLS=DIR, the ros2 command line)'
    spec = importlib.util.spec_from_file_location(name.split('.')[0], LAUNCH / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module, module.generate_launch_description()


@pytest.mark.parametrize('name', sorted(ARGUMENTS))
def test_the_launch_file_declares_its_arguments_with_their_defaults(name):
    _, description = _launch_description(name)  # fails without launch_ros
    # imported after the check: without ROS's launch, `launch` is this repository's folder
    from launch.actions import DeclareLaunchArgument
    declared = {entity.name: entity for entity in description.entities
                if isinstance(entity, DeclareLaunchArgument)}
    assert set(declared) == set(ARGUMENTS[name])
    for argument, default in ARGUMENTS[name].items():
        if default is not None:
            assert [text.text for text in declared[argument].default_value] == [default] \
                or (default == '' and not declared[argument].default_value), argument


def test_crane_hw_reads_the_joints_comma_separated_or_as_a_yaml_list():
    module, _ = _launch_description('crane_hw.launch.py')
    assert module.joint_names('trolley, pendulum') == ['trolley', 'pendulum']
    assert module.joint_names("['trolley', 'pendulum']") == ['trolley', 'pendulum']
    with pytest.raises(RuntimeError, match='two joints'):
        module.joint_names('trolley')
