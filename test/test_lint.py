"""The ament linters ROS packages run as tests: flake8 with ament's settings, and pep257."""

from pathlib import Path

from ament_flake8.main import main_with_errors
from ament_pep257.main import main as pep257_main
import pytest

ROOT = Path(__file__).resolve().parents[1]
LINTED = [str(ROOT / name) for name in ('crane_adaptive', 'test', 'benchmarks', 'launch',
                                        'setup.py')]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=LINTED)
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = pep257_main(argv=LINTED)
    assert rc == 0, 'Found code style errors / warnings (see the output above)'
