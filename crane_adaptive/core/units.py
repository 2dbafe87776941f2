"""Units and physical bounds, defined here once for the core and the nodes."""

import math
from typing import Final

NANOSECONDS: Final = 1_000_000_000  # per second: stamps are integer nanoseconds

# Assumption 1, |q2| < pi/2: the domain of the maps of Section 3.1 and of the laws. Not the
# fault threshold safety.swing_limit, which the supervised loop applies well inside it.
ASSUMPTION_1_SWING_BOUND: Final = 0.5 * math.pi


def satisfies_assumption_1(swing_angle: float) -> bool:
    """Tell whether |q2| < pi/2 (Assumption 1); False for NaN."""
    return abs(swing_angle) < ASSUMPTION_1_SWING_BOUND
