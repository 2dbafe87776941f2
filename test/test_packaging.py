"""The colcon / ament_python layout: `colcon build` installs what `ros2 run` needs."""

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
    assert {'rclpy', 'std_msgs', 'sensor_msgs', 'python3-numpy', 'python3-scipy'} <= depends
    assert (ROOT / 'resource' / 'crane_adaptive').is_file()


@pytest.mark.slow
def test_colcon_build_installs_console_scripts_into_lib_and_config_into_share(tmp_path):
    colcon = shutil.which('colcon') or str(Path(sys.executable).with_name('colcon'))
    if not Path(colcon).exists():
        pytest.skip('colcon is not installed')
    source = tmp_path / 'src' / 'crane_adaptive'
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', 'runs', '*.egg-info', '__pycache__',
        '.pytest_cache'))
    completed = subprocess.run([colcon, 'build', '--base-paths', 'src'], cwd=tmp_path,
                               capture_output=True, text=True, timeout=600,
                               env=dict(os.environ))
    assert completed.returncode == 0, completed.stdout + completed.stderr
    prefix = tmp_path / 'install' / 'crane_adaptive'
    executable = prefix / 'lib' / 'crane_adaptive' / 'crane-adaptive'
    assert executable.is_file() and os.access(executable, os.X_OK)
    share = prefix / 'share' / 'crane_adaptive'
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'paper.yaml').is_file()
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'crane_adaptive'
    assert marker.is_file()
    # The installed console script runs (from the install space, not the source tree).
    completed = subprocess.run([str(executable), 'simulate', '--duration', '2', '--no-record',
                                '--out', str(tmp_path / 'out')], capture_output=True,
                               text=True, timeout=120, cwd=tmp_path,
                               env={**os.environ, 'PYTHONPATH': ''})
    assert completed.returncode == 0, completed.stderr
    assert (tmp_path / 'out' / 'summary.json').is_file()
