"""argparse types shared by the commands."""

import argparse


def positive_int(text: str) -> int:
    """Parse an integer of at least 1 (an argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not an integer')
    if value < 1:
        raise argparse.ArgumentTypeError(f'{text!r} must be at least 1')
    return value


def positive_float(text: str) -> float:
    """Parse a positive, finite number (an argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number')
    if not value > 0.0 or value == float('inf'):
        raise argparse.ArgumentTypeError(f'{text!r} must be a positive, finite number')
    return value
