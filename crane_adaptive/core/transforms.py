"""
Coordinate maps of Section 3.1: x -> p = T(x) (3.9) -> xi = S(p) (3.12), and (3.14).

All functions work on plain floats (the controller calls them every sample) and on tuples.
Assumption 1 (|x3| < pi/2) is the domain of every map here.
"""

import math
from typing import Sequence, SupportsFloat

# A 4-vector of the crane: x = [q1, q1', q2, q2'], p = T(x) or xi = S(p).
State = tuple[float, float, float, float]


def as_state(values: Sequence[SupportsFloat]) -> State:
    """Any sequence of 4 numbers as a 4-tuple of floats (ValueError for another length)."""
    first, second, third, fourth = values
    return (float(first), float(second), float(third), float(fourth))


def chi(x3: float, cable_length: float) -> float:
    """
    Compute l * int_0^x3 sec(s) ds = l * log((1 + tan(x3/2)) / (1 - tan(x3/2))), chi of (3.9).

    Written as l * atanh(sin(x3)), the same function (inverse Gudermannian), accurate near 0.
    """
    return cable_length * math.atanh(math.sin(x3))


def state_to_p(x: Sequence[float], cable_length: float) -> State:
    """Map x to p = T(x) of (3.9)."""
    return _state_to_p(_four(x), cable_length)


def p_to_state(p: Sequence[float], cable_length: float) -> State:
    """Map p back to x = T^-1(p), the inverse of (3.9)."""
    return _p_to_state(_four(p), cable_length)


def p_to_xi(p: Sequence[float], gravity: float) -> State:
    """Map p to xi = S(p) of (3.12)."""
    return _p_to_xi(_four(p), gravity)


def xi_to_p(xi: Sequence[float], gravity: float) -> State:
    """Map xi to p = S^-1(xi): p3 = atan(-xi3/g), p4 = -g xi4 / (g^2 + xi3^2)."""
    return _xi_to_p(_four(xi), gravity)


def state_to_xi(x: State, cable_length: float, gravity: float) -> State:
    """Map x to xi = S(T(x)), for a 4-tuple x (the maps above take any sequence)."""
    return _p_to_xi(_state_to_p(x, cable_length), gravity)


def xi_to_state(xi: State, cable_length: float, gravity: float) -> State:
    """Map xi to x = T^-1(S^-1(xi)); the paper prints S^I(T^I(.)) after (3.24) (D6)."""
    return _p_to_state(_xi_to_p(xi, gravity), cable_length)


def _four(values: Sequence[float]) -> State:
    """Return the 4 entries of a sequence (tuple, list, array row) as a tuple, unconverted."""
    first, second, third, fourth = values
    return (first, second, third, fourth)


def _state_to_p(x: State, cable_length: float) -> State:
    x1, x2, x3, x4 = x
    return (x1 + cable_length * math.atanh(math.sin(x3)),
            x2 + cable_length * x4 / math.cos(x3), x3, x4)


def _p_to_state(p: State, cable_length: float) -> State:
    p1, p2, p3, p4 = p
    return (p1 - cable_length * math.atanh(math.sin(p3)),
            p2 - cable_length * p4 / math.cos(p3), p3, p4)


def _p_to_xi(p: State, gravity: float) -> State:
    p1, p2, p3, p4 = p
    tangent = math.tan(p3)
    return (p1, p2, -gravity * tangent, -gravity * (1.0 + tangent * tangent) * p4)


def _xi_to_p(xi: State, gravity: float) -> State:
    xi1, xi2, xi3, xi4 = xi
    return (xi1, xi2, math.atan(-xi3 / gravity),
            -gravity * xi4 / (gravity * gravity + xi3 * xi3))


def input_gain(xi3: float, gravity: float) -> float:
    """g(xi) = -g (1 + tan^2(atan(-xi3/g))) = -(g^2 + xi3^2) / g of (3.14); never zero."""
    return -(gravity * gravity + xi3 * xi3) / gravity


def drift(xi3: float, xi4: float, gravity: float) -> float:
    """F(xi) = 2 tan(p3) p4^2 of (3.14), expressed in xi: -2 g xi3 xi4^2 / (g^2 + xi3^2)^2."""
    squared_norm = gravity * gravity + xi3 * xi3
    return -2.0 * gravity * xi3 * xi4 * xi4 / (squared_norm * squared_norm)


def assumption2_term(xi3: float, xi4: float, cable_length: float, gravity: float) -> float:
    """Compute l xi3 xi4^2 / (g^2 + xi3^2)^(3/2), the term of (3.13) neglected in (3.16)."""
    return cable_length * xi3 * xi4 * xi4 / math.pow(gravity * gravity + xi3 * xi3, 1.5)


def p_derivative(p: Sequence[float], swing_acceleration: float, cable_length: float,
                 gravity: float) -> State:
    """dp/dt of (3.11), with U = swing acceleration d(x4)/dt."""
    _, p2, p3, p4 = p
    return (p2, math.tan(p3) * (-gravity + cable_length * p4 * p4 / math.cos(p3)), p4,
            swing_acceleration)


def xi_derivative(xi: Sequence[float], swing_acceleration: float, cable_length: float,
                  gravity: float) -> State:
    """dxi/dt of (3.13), with V = g(xi) [U + F(xi)] of (3.14)."""
    _, xi2, xi3, xi4 = xi
    v = input_gain(xi3, gravity) * (swing_acceleration + drift(xi3, xi4, gravity))
    return (xi2, xi3 - assumption2_term(xi3, xi4, cable_length, gravity), xi4, v)
