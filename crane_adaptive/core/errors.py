"""Errors of the simulator (interpreted: mypyc cannot compile RuntimeError subclasses)."""


class SimulationDiverged(RuntimeError):
    """The closed loop left the crane's domain (|q2| >= pi/2, or the state overflowed)."""
