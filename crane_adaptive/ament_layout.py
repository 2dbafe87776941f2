"""
Make a pip install visible to ``ros2 run`` and ``ros2 launch``: the layout colcon installs.

    python -m crane_adaptive.ament_layout [--prefix PREFIX]

In PREFIX (default: ``sys.prefix``, the venv) it creates what is missing of:

- ``lib/crane_adaptive/<script>`` for every console script of the package, a symlink to
  ``../../bin/<script>`` (``ros2 run`` looks in ``lib/<package>``);
- ``share/ament_index/resource_index/packages/crane_adaptive``, the ament index marker
  (``ros2 pkg``, ``get_package_share_directory``);
- ``share/crane_adaptive/``: ``package.xml``, ``config/*.yaml``, ``launch/*.launch.py``,
  ``urdf/*.urdf``, ``foxglove/*.json``.

A non-editable ``pip install .`` has already put the marker and ``share/crane_adaptive/`` there
(setup.py's data_files); only ``lib/crane_adaptive`` is added. For an editable install
(``make install``) the ``share`` files are symlinks into the source tree, so edits show; file
by file, because ``ros2 launch`` does not look into a symlinked folder. Run it again after
adding a launch or config file: what is in place is left alone. ROS finds the prefix through
``AMENT_PREFIX_PATH``.
"""

import argparse
from importlib.metadata import distribution
import os
from pathlib import Path
import sys

PACKAGE = 'crane_adaptive'
SHARED_FILES = ('package.xml', 'config/*.yaml', 'launch/*.launch.py', 'urdf/*.urdf',
                'foxglove/*.json')  # as setup.py's
SOURCE_TREE = Path(__file__).resolve().parents[1]  # the checkout, for an editable install


def console_scripts() -> list:
    """Return the names of the package's console scripts (setup.py's entry points)."""
    return sorted(entry.name for entry in distribution(PACKAGE).entry_points
                  if entry.group == 'console_scripts')


def _link(link: Path, target, created: list) -> None:
    """Create the symlink ``link`` -> ``target`` unless ``link`` exists (or is that link)."""
    if link.is_symlink() and os.readlink(link) == os.fspath(target):
        return
    if link.is_symlink():  # a stale link (another checkout): replace it
        link.unlink()
    elif link.exists():
        return
    link.parent.mkdir(parents=True, exist_ok=True)
    link.symlink_to(target)
    created.append(link)


def make_layout(prefix: Path) -> list:
    """Create the layout in ``prefix``; return the paths created."""
    created: list = []
    for script in console_scripts():
        if not (prefix / 'bin' / script).exists():
            raise SystemExit(f'{prefix / "bin" / script} is missing: is {PACKAGE} installed '
                             f'in {prefix}?')
        _link(prefix / 'lib' / PACKAGE / script, Path('..', '..', 'bin', script), created)
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    if not marker.exists():
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch()
        created.append(marker)
    share = prefix / 'share' / PACKAGE
    if (share / 'package.xml').exists() and not (share / 'package.xml').is_symlink():
        return created  # installed by pip install . (data_files)
    if not (SOURCE_TREE / 'package.xml').is_file():
        raise SystemExit(f'{share} is missing and there is no source tree to link it to: '
                         f'reinstall with pip install .')
    for pattern in SHARED_FILES:
        for source in sorted(SOURCE_TREE.glob(pattern)):
            relative = source.relative_to(SOURCE_TREE)
            if (share / relative.parent).is_symlink():  # a linked folder: ros2 launch skips it
                (share / relative.parent).unlink()
            _link(share / relative, source, created)
    return created


def main(argv=None) -> int:
    """Create the layout; print what was created."""
    parser = argparse.ArgumentParser(
        prog='python -m crane_adaptive.ament_layout',
        description='Add the ament layout (lib/crane_adaptive, the ament index, '
        'share/crane_adaptive) to a pip install prefix.')
    parser.add_argument('--prefix', type=Path, default=Path(sys.prefix),
                        help='install prefix (default: %(default)s)')
    options = parser.parse_args(argv)
    created = make_layout(options.prefix)
    print(f'{PACKAGE}: ament layout in {options.prefix} '
          + (f'({len(created)} entries created)' if created else '(already complete)'))
    print(f'  before ros2 run / ros2 launch: export AMENT_PREFIX_PATH={options.prefix.resolve()}'
          '${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
