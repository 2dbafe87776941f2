"""
The paper and the plant: the model, the laws, the loop, the simulator and the configuration.

Model (2.1), transforms, filters, estimator, control law, baselines, loop, supervisor,
reference, simulator, plant, scenarios, metrics and the typed configuration.

It imports nothing else of the package and no rclpy (import-linter contracts); the ROS nodes,
the study and the CLI wrap it.

The hot-path modules may be compiled in place with mypyc (``make install`` does it, with
``CRANE_ADAPTIVE_MYPYC=1``). A compiled module always shadows its source, so a compiled module
older than its source is refused here with a clear error instead of silently running old code.
"""

from importlib.machinery import EXTENSION_SUFFIXES
from pathlib import Path

_FOLDER = Path(__file__).resolve().parent


def _compiled_files() -> dict:
    """Map each compiled module name in this folder to its extension file."""
    return {path.name.split('.')[0]: path for suffix in EXTENSION_SUFFIXES
            for path in _FOLDER.glob(f'*{suffix}')}


def compiled_modules() -> list:
    """Names of the core modules that are compiled extensions in this installation."""
    return sorted(_compiled_files())


def _refuse_stale_compiled_modules() -> None:
    for name, compiled in _compiled_files().items():
        source = _FOLDER / f'{name}.py'
        if source.exists() and source.stat().st_mtime > compiled.stat().st_mtime:
            raise ImportError(
                f'{compiled.name} is older than {source.name}: the compiled core would run '
                f'old code. Rebuild it (make install) or delete the compiled files '
                f'(crane_adaptive/core/*.so and crane_adaptive_core__mypyc.*.so).')


_refuse_stale_compiled_modules()
