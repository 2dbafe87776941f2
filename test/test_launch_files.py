"""
The launch files compile and declare the documented arguments.

``launch_ros`` comes with the ROS 2 command line that ``make install`` puts in the venv (from
ROS2_TOOLS); test_documented_commands.py runs docs/ros.md's ``ros2 launch`` lines. The tests
below run ``ros2 launch``: a wrong argument or params file is refused with one line before a
node starts; a node that fails ends the launch, status 1.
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


def ros2_launch(name: str, *arguments: str, timeout: float = 60.0):
    """Run ``ros2 launch crane_adaptive NAME ARGUMENTS`` to its end; (status, output)."""
    import os
    import subprocess
    import sys

    ros2 = Path(sys.executable).with_name('ros2')
    assert ros2.exists() and importlib.util.find_spec('launch_ros') is not None, \
        'ros2 launch is not installed: make install (ROS2_TOOLS=DIR, the ros2 command line)'
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'  # conftest
    environment = {**os.environ, 'AMENT_PREFIX_PATH': sys.prefix}
    completed = subprocess.run([str(ros2), 'launch', 'crane_adaptive', name, *arguments],
                               capture_output=True, text=True, timeout=timeout,
                               stdin=subprocess.DEVNULL, env=environment)
    return completed.returncode, completed.stdout + completed.stderr


def refused(output: str) -> str:
    """Return the launch's one error line; assert no node started and no traceback."""
    errors = [line for line in output.splitlines() if line.startswith('[ERROR]')]
    assert len(errors) == 1, output
    assert 'Traceback' not in output and 'process started' not in output, output
    return errors[0]


@pytest.mark.parametrize('name, argument, expected', [
    ('crane_sim.launch.py', 'durration:=3.0',
     "unknown launch argument 'durration' (did you mean 'duration'?)"),
    ('crane_hw.launch.py', 'jionts:=a,b',
     "unknown launch argument 'jionts' (did you mean 'joints'?)")])
def test_a_misspelt_launch_argument_is_refused_with_the_nearest_name(name, argument, expected):
    status, output = ros2_launch(name, argument)
    assert status != 0
    assert expected in refused(output)


@pytest.mark.parametrize('arguments, expected', [
    (['controller_kind:=foo', 'duration:=3.0'], 'controller_kind: must be one of'),
    (['duration:=-5.0'], 'simulation.duration = -5.0 is out of range'),
    (['duration:=abc'], 'duration:=abc is not a number'),
    (['params_file:={missing}'], 'cannot read params file {missing}'),
    (['params_file:={broken}'], '{broken}: invalid YAML'),
    (['params_file:={misspelt}'], "{misspelt}: unknown parameter 'controller.windw'"),
    (['params_file:={string}'], 'controller.window must be a number')])
def test_a_wrong_argument_or_params_file_ends_the_launch_before_a_node_starts(
        arguments, expected, tmp_path):
    files = {'missing': tmp_path / 'missing.yaml', 'broken': tmp_path / 'broken.yaml',
             'misspelt': tmp_path / 'misspelt.yaml', 'string': tmp_path / 'string.yaml'}
    files['broken'].write_text('/**:\n  ros__parameters:\n    controller: [window\n')
    files['misspelt'].write_text('/**:\n  ros__parameters:\n    controller: {windw: 5.0}\n')
    files['string'].write_text('/**:\n  ros__parameters:\n    controller: {window: abc}\n')
    status, output = ros2_launch('crane_sim.launch.py',
                                 *[argument.format(**files) for argument in arguments])
    assert status != 0
    assert expected.format(**files) in refused(output)


def test_a_node_that_fails_to_start_ends_the_launch_with_a_non_zero_status(tmp_path):
    # the recorder refuses an output that exists: the plant and the others must not wait
    existing = tmp_path / 'run.mcap'
    existing.write_bytes(b'')
    status, output = ros2_launch('crane_sim.launch.py', 'duration:=3.0', 'visualizer:=false',
                                 f'record:={existing}')
    assert status == 1, output
    assert 'recorder-1 exited with status 2' in output, output
    assert 'Traceback' not in output, output


def test_a_launch_that_runs_to_its_end_exits_zero():
    status, output = ros2_launch('crane_sim.launch.py', 'duration:=2.0', 'visualizer:=false')
    assert status == 0, output
    assert 'simulation finished' in output and '[ERROR]' not in output, output
