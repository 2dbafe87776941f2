"""
The layering is a contract: import-linter's contracts in .importlinter hold for the package.

Layers, from the top: the CLI; the nodes and the study (independent of each other); the
figures; recording; the codec and the topic names; the core. Only the nodes import ROS, and
no two modules or subpackages import each other in a circle. A broken contract fails here with
the offending import named, shown on a copy of the package with one bad import added.
"""

from pathlib import Path
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).with_name('lint-imports')


def _lint_imports(cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(LINT_IMPORTS), '--no-cache'], cwd=cwd, capture_output=True,
                          text=True, timeout=300)


def _package_copy(tmp_path: Path) -> Path:
    """Copy the package's sources and .importlinter into ``tmp_path`` (no compiled modules)."""
    shutil.copy(ROOT / '.importlinter', tmp_path)
    shutil.copytree(ROOT / 'crane_adaptive', tmp_path / 'crane_adaptive',
                    ignore=shutil.ignore_patterns('*.so', '__pycache__'))
    return tmp_path


def _add_line(path: Path, line: str) -> None:
    path.write_text(path.read_text() + f'\n{line}  # noqa\n')


def test_the_package_keeps_every_contract():
    result = _lint_imports(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'Contracts: 3 kept, 0 broken.' in result.stdout


@pytest.mark.parametrize('module, line, named', [
    ('core/units.py', 'from ..nodes import signals',
     'crane_adaptive.core.units -> crane_adaptive.nodes.signals'),
    ('nodes/plant.py', 'from ..study import family',
     'crane_adaptive.nodes.plant -> crane_adaptive.study.family'),
    ('study/tune.py', 'from ..cli import arguments',
     'crane_adaptive.study.tune -> crane_adaptive.cli.arguments'),
    ('recording/read.py', 'import rclpy',
     'crane_adaptive.recording.read -> rclpy'),
    ('nodes/signals.py', 'from . import runtime', '.signals -> .runtime'),
], ids=['core imports nodes', 'nodes import the study', 'the study imports the CLI',
        'recording imports rclpy', 'a circle in nodes'])
def test_a_broken_contract_fails_and_names_the_import(tmp_path, module, line, named):
    copy = _package_copy(tmp_path)
    _add_line(copy / 'crane_adaptive' / module, line)
    result = _lint_imports(copy)
    assert result.returncode == 1, result.stdout + result.stderr
    assert 'BROKEN' in result.stdout and named in result.stdout, result.stdout
