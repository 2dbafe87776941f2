"""
The ``crane-adaptive`` command: simulate, evaluate, tune, payload-report, margins and design.

Holds the argument parsing, the commands' output and the one progress bar. It may import every
other part of the package; nothing in the package imports it (an import-linter contract).
"""

from .main import main

__all__ = ['main']
