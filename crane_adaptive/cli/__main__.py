"""``python -m crane_adaptive.cli``: the same as ``crane-adaptive``."""

import sys

from .main import main

sys.exit(main())
