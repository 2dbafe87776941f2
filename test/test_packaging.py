"""The colcon / ament_python layout: `colcon build` installs what `ros2 run` needs."""

from importlib.machinery import EXTENSION_SUFFIXES
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_package_xml_is_format_3_ament_python_with_the_runtime_dependencies():
    package = ElementTree.parse(ROOT / 'package.xml').getroot()
    assert package.get('format') == '3'
    assert package.findtext('name') == 'crane_adaptive'
    assert package.find('export/build_type').text == 'ament_python'
    depends = {element.text for element in package.findall('exec_depend')}
    assert {'rclpy', 'std_msgs', 'sensor_msgs', 'rosgraph_msgs', 'diagnostic_msgs',
            'rcl_interfaces', 'launch_ros', 'python3-numpy', 'python3-scipy'} <= depends
    assert 'std_srvs' in {element.text for element in package.findall('depend')}
    tests = {element.text for element in package.findall('test_depend')}
    assert {'ament_flake8', 'ament_pep257', 'python3-pytest'} <= tests
    assert (ROOT / 'resource' / 'crane_adaptive').is_file()


@pytest.mark.slow
def test_colcon_build_installs_console_scripts_into_lib_and_config_into_share(tmp_path):
    colcon = shutil.which('colcon') or str(Path(sys.executable).with_name('colcon'))
    if not Path(colcon).exists():
        pytest.skip('colcon is not installed')
    source = tmp_path / 'src' / 'crane_adaptive'
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', 'runs', '*.egg-info', '__pycache__',
        '.pytest_cache', '*.so'))
    completed = subprocess.run([colcon, 'build', '--base-paths', 'src'], cwd=tmp_path,
                               capture_output=True, text=True, timeout=600,
                               env=dict(os.environ))
    assert completed.returncode == 0, completed.stdout + completed.stderr
    prefix = tmp_path / 'install' / 'crane_adaptive'
    executable = prefix / 'lib' / 'crane_adaptive' / 'crane-adaptive'
    for name in ('crane-adaptive', 'plant', 'controller', 'reference', 'recorder', 'bringup',
                 'visualizer'):
        script = prefix / 'lib' / 'crane_adaptive' / name  # where `ros2 run` looks
        assert script.is_file() and os.access(script, os.X_OK), name
    share = prefix / 'share' / 'crane_adaptive'
    assert (share / 'package.xml').is_file()
    assert (share / 'launch' / 'crane_sim.launch.py').is_file()
    assert (share / 'launch' / 'crane_hw.launch.py').is_file()
    assert (share / 'config' / 'paper.yaml').is_file()
    assert (share / 'urdf' / 'crane.urdf').is_file()
    assert (share / 'foxglove' / 'crane.json').is_file()
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'crane_adaptive'
    assert marker.is_file()
    # The install space is self-contained pure Python: run its console script on it alone
    # and compare with the package under test (compiled in place by `make install`, or not).
    site_packages = next((prefix / 'lib').glob('python3*/site-packages'))
    environment = {**os.environ, 'PYTHONPATH': str(site_packages),
                   'AMENT_PREFIX_PATH': str(prefix)}
    probe = subprocess.run(
        [sys.executable, '-c', 'import crane_adaptive.core as core; '
         'from crane_adaptive.core.config import default_config_path; '
         'print(core.__file__); print(core.compiled_modules()); print(default_config_path())'],
        capture_output=True, text=True, cwd=tmp_path, env=environment, check=True)
    module_file, compiled, config_path = probe.stdout.splitlines()
    assert module_file.startswith(str(site_packages)) and compiled == '[]'
    assert config_path == str(share / 'config' / 'paper.yaml')
    summaries = {}
    for name, command, env in (('installed', [str(executable)], environment),
                               ('tested', [sys.executable, '-m', 'crane_adaptive.cli'],
                                dict(os.environ))):
        out = tmp_path / name
        completed = subprocess.run([*command, 'simulate', '--duration', '30', '--no-record',
                                    '--out', str(out)], capture_output=True, text=True,
                                   timeout=120, cwd=tmp_path if name == 'installed' else ROOT,
                                   env=env)
        assert completed.returncode == 0, completed.stderr
        summary = json.loads((out / 'summary.json').read_text())
        summary.pop('wall_time_s')
        summaries[name] = summary
    # Compiled and interpreted cores compute the same floating-point operations in order.
    assert summaries['installed'] == summaries['tested']


def test_a_compiled_module_older_than_its_source_is_refused(tmp_path):
    package = tmp_path / 'crane_adaptive'
    shutil.copytree(ROOT / 'crane_adaptive', package,
                    ignore=shutil.ignore_patterns('*.so', '__pycache__'))
    stale = package / 'core' / f'model{EXTENSION_SUFFIXES[0]}'
    stale.write_bytes(b'not loaded: the check runs first')
    os.utime(stale, (1_000_000_000, 1_000_000_000))
    completed = subprocess.run([sys.executable, '-c', 'import crane_adaptive.core.model'],
                               capture_output=True, text=True, cwd=tmp_path,
                               env={**os.environ, 'PYTHONPATH': str(tmp_path)})
    assert completed.returncode != 0
    assert f'model{EXTENSION_SUFFIXES[0]} is older than model.py' in completed.stderr
    os.utime(stale)  # newer than the source now: accepted (and then fails to load, as junk)
    completed = subprocess.run([sys.executable, '-c', 'import crane_adaptive.core'],
                               capture_output=True, text=True, cwd=tmp_path,
                               env={**os.environ, 'PYTHONPATH': str(tmp_path)})
    assert completed.returncode == 0, completed.stderr


def _pip_route_prefix() -> Path:
    prefix = Path(sys.prefix)
    if not (prefix / 'bin' / 'controller').exists():
        pytest.skip(f'crane_adaptive is not installed in {prefix} (make install)')
    return prefix


def test_make_install_gives_the_venv_the_layout_ros2_run_and_ros2_launch_look_for():
    prefix = _pip_route_prefix()
    from importlib.metadata import distribution
    scripts = {entry.name for entry in distribution('crane_adaptive').entry_points
               if entry.group == 'console_scripts'}
    assert {'plant', 'controller', 'reference', 'recorder', 'bringup', 'visualizer'} <= scripts
    for name in scripts:
        script = prefix / 'lib' / 'crane_adaptive' / name  # where `ros2 run` looks
        assert script.resolve() == (prefix / 'bin' / name).resolve(), name
        assert os.access(script, os.X_OK), name
    share = prefix / 'share' / 'crane_adaptive'
    for relative in ('package.xml', 'config/paper.yaml', 'launch/crane_sim.launch.py',
                     'launch/crane_hw.launch.py', 'urdf/crane.urdf', 'foxglove/crane.json'):
        # editable install: links to the tree, file by file (ros2 launch skips linked folders)
        assert (share / relative).resolve() == ROOT / relative, relative
        assert not (share / relative).parent.is_symlink(), relative
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'crane_adaptive'
    assert marker.is_file()


def test_the_ament_index_finds_the_venv_with_ament_prefix_path_set_to_it():
    prefix = _pip_route_prefix()
    probe = subprocess.run(
        [sys.executable, '-c', 'from ament_index_python.packages import '
         'get_package_prefix, get_package_share_directory; '
         "print(get_package_prefix('crane_adaptive')); "
         "print(get_package_share_directory('crane_adaptive'))"],
        capture_output=True, text=True, timeout=60, check=True,
        env={**os.environ, 'AMENT_PREFIX_PATH': str(prefix)})
    assert probe.stdout.splitlines() == [str(prefix), str(prefix / 'share' / 'crane_adaptive')]


def test_the_script_in_lib_crane_adaptive_runs_a_node_and_stops_cleanly_on_sigint(
        ros_context):
    import signal
    import time

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.task import Future
    from std_msgs.msg import Float64

    from process_helpers import problems, start, stop

    prefix = _pip_route_prefix()
    process = start([str(prefix / 'lib' / 'crane_adaptive' / 'reference'), '--ros-args',
                     '-p', 'simulation.duration:=1.0'])
    listener = Node('listener', context=ros_context)
    received = Future()
    listener.create_subscription(Float64, 'reference',
                                 lambda message: received.set_result(message), 10)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(listener)
    try:
        deadline = time.monotonic() + 30.0
        while not received.done() and time.monotonic() < deadline and process.poll() is None:
            executor.spin_until_future_complete(received, 0.1)
        assert received.done(), 'no set-point from lib/crane_adaptive/reference'
    finally:
        status, output = stop(process, signal.SIGINT, timeout=30)
        listener.destroy_node()
        executor.shutdown()
    assert not problems('lib/crane_adaptive/reference', status, output)
