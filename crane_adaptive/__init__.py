"""crane_adaptive: adaptive disturbance-rejection control of a 2D overhead crane (DREM + IV)."""

__version__ = '0.1.0'
