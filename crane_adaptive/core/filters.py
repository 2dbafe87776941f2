"""
First-order filters k/(s+k) and ks/(s+k), discretised exactly for the sample period.

A sampled signal is reconstructed between samples by linear interpolation (first-order hold)
and the filter ODE y' = k (u - y) is solved exactly over the period: with a = exp(-k h) and
beta = (1 - a) / (k h),

    y[n] = a y[n-1] + (1 - beta) u[n] + (beta - a) u[n-1].

This is exact for piecewise-linear inputs; for a smooth input the error is bounded by
h^2/8 max|u''| (the interpolation error; the filter has unit DC gain and a positive kernel).
The command tau is held constant over each period (zero-order hold), so z = k/(s+k)[tau] uses
the exact ZOH form y[n] = a y[n-1] + (1 - a) u[n-1]. The high-pass is ks/(s+k)[u] = k (u - y).
See docs/derivation.md, "Discretisation". Each filter keeps its own coefficients, and every
update is given the period it closes (the coefficients are recomputed when it changes).
"""

import math


class FirstOrderHoldCoefficients:
    """(a, 1 - beta, beta - a) of the first-order-hold discretisation of k/(s+k)."""

    gain: float
    dt: float
    decay: float
    current_weight: float
    previous_weight: float
    hold_weight: float

    def __init__(self, gain: float, dt: float) -> None:
        if not gain > 0.0:
            raise ValueError(f'filter gain {gain!r} must be positive')
        self.gain = gain
        self.set_period(dt)

    def set_period(self, dt: float) -> None:
        """Recompute for a new sample period."""
        if not dt > 0.0:
            raise ValueError(f'sample period {dt!r} must be positive')
        gain = self.gain
        kh = gain * dt
        one_minus_a = -math.expm1(-kh)
        beta = one_minus_a / kh
        self.dt = dt
        self.decay = 1.0 - one_minus_a
        self.current_weight = 1.0 - beta
        self.previous_weight = beta - self.decay
        self.hold_weight = one_minus_a


class LowPassFilter:
    """k/(s+k)[u] of a sampled, linearly interpolated signal (exact discretisation)."""

    def __init__(self, gain: float, dt: float) -> None:
        self.coefficients = FirstOrderHoldCoefficients(gain, dt)
        self.output: float | None = None
        self.last_input: float = 0.0

    def reset(self, value: float, output: float | None = None) -> None:
        """Start at ``output`` (default: the steady state of a constant ``value``)."""
        self.last_input = value
        self.output = value if output is None else output

    def clear(self) -> None:
        """Forget the history: the next sample starts the filter at its steady state."""
        self.output = None

    def update(self, value: float, dt: float) -> float:
        """Take the sample ``value``, ``dt`` after the previous one; return the output."""
        previous = self.output
        if previous is None:
            self.reset(value)
            return value
        c = self.coefficients
        if dt != c.dt:
            c.set_period(dt)
        output = c.decay * previous + c.current_weight * value \
            + c.previous_weight * self.last_input
        self.output = output
        self.last_input = value
        return output


class HighPassFilter(LowPassFilter):
    """
    ks/(s+k)[u] = k (u - k/(s+k)[u]), i.e. a filtered derivative of u.

    With the FOH coefficients this is v[n] = s_n + exp(-k h) (v[n-1] - s_n), s_n the slope
    (u[n] - u[n-1]) / h: a low-pass of the finite difference (docs/derivation.md, D11).
    """

    def update(self, value: float, dt: float) -> float:
        """Take the sample ``value``, ``dt`` after the previous one; return the output."""
        return self.coefficients.gain * (value - LowPassFilter.update(self, value, dt))


class HeldInputLowPassFilter:
    """k/(s+k)[u] of a zero-order-held input, exact: y[n] = a y[n-1] + (1 - a) u[n-1]."""

    def __init__(self, gain: float, dt: float, initial_output: float = 0.0) -> None:
        self.coefficients = FirstOrderHoldCoefficients(gain, dt)
        self.output: float = initial_output

    def update(self, held_input: float, dt: float) -> float:
        """Advance one period ``dt`` during which ``held_input`` was applied."""
        c = self.coefficients
        if dt != c.dt:
            c.set_period(dt)
        output = c.decay * self.output + c.hold_weight * held_input
        self.output = output
        return output


class FilteredRegressor:
    """
    Compute varphi(x) and varphi_bar(x) of (3.22) from one sampled state trajectory.

        varphi_bar = cos(x3) ks/(s+k)[x4] + k/(s+k)[sin(x3) (x4 ks/(s+k)[x4] / k - x4^2)]
        varphi     = [ks/(s+k)[x2], ks/(s+k)[x2] + l varphi_bar]

    so that (M + m) ks/(s+k)[x2] + m l ks/(s+k)[x4 cos x3] = varphi^T theta: the swapping
    lemma turns ks/(s+k)[x4 cos x3] into varphi_bar. The paper prints the lemma without the
    1/k, which is right only for k = 1 (docs/derivation.md, D5). The same class filters x_ref
    for the instrument (3.24). Filters start at the steady state of the first sample (the crane
    at rest before).
    """

    def __init__(self, gain: float, dt: float, cable_length: float) -> None:
        self.cable_length: float = cable_length
        self.gain: float = gain
        self.trolley_velocity = HighPassFilter(gain, dt)
        self.swing_velocity = HighPassFilter(gain, dt)
        self.coupling = LowPassFilter(gain, dt)
        self.varphi: tuple[float, float] = (0.0, 0.0)
        self.varphi_bar: float = 0.0

    def update(self, x2: float, x3: float, x4: float, dt: float) -> tuple[float, float]:
        """Filter one sample of (x2, x3, x4), ``dt`` after the last; return varphi."""
        filtered_x2 = self.trolley_velocity.update(x2, dt)
        filtered_x4 = self.swing_velocity.update(x4, dt)
        coupled = self.coupling.update(
            math.sin(x3) * (x4 * filtered_x4 / self.gain - x4 * x4), dt)
        self.varphi_bar = varphi_bar = math.cos(x3) * filtered_x4 + coupled
        self.varphi = (filtered_x2, filtered_x2 + self.cable_length * varphi_bar)
        return self.varphi
