"""
The ament linters ROS packages run as tests: flake8 with ament's settings, and pep257.

Each runs in a process of its own, as ament's CMake lint tests do: flake8 forks worker
processes, and a fork of this process (whose earlier tests left DDS threads behind) can
deadlock in the child.
"""

from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINTED = [str(ROOT / name) for name in ('crane_adaptive', 'test', 'benchmarks', 'launch',
                                        'setup.py')]


def _run(module: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', module, *LINTED], capture_output=True,
                          text=True, timeout=600, cwd=ROOT)


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    result = _run('ament_flake8.main')
    assert result.returncode == 0, f'code style errors / warnings:\n{result.stdout}'


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    result = _run('ament_pep257.main')
    assert result.returncode == 0, f'code style errors / warnings:\n{result.stdout}'
