"""IV-DREM estimator of Section 3.3: (3.24)-(3.32).

Per sample, from the instrument zeta (3.24), z = k/(s+k)[tau] and varphi (3.22):

    vartheta(t) = int_{t-T}^t zeta z ds,   psi(t) = int_{t-T}^t zeta varphi^T ds       (3.25)
    (F Y)' = F' vartheta,  (F Phi)' = F' psi,  F(t) = F0 + t^p - t0^p                    (3.26)
    c = 1 + ||Phi||_F,  Delta = det(Phi) / c^2,  Ycal = adj(Phi) Y / c^2               (3.29)
    theta_hat' = -gamma Delta (Delta theta_hat - Ycal)                                   (3.32)

(3.26) is written in its integrated form: F Y changes by F' vartheta, which the code
integrates with the trapezoidal rule. (3.29) as printed normalises Phi only; Y must be divided
by the same 1 + ||Phi|| for Ycal = Delta theta + Wcal to hold (docs/derivation.md, D4).
(3.32) is solved exactly over the period with Delta and Ycal held, so the update is stable for
any gamma and period.
"""

from collections import deque
import math

WINDOW_ENTRIES = 6  # vartheta (2) and psi (2 x 2, row-major)


class SlidingWindowIntegral:
    """int_{t-T}^t of the 6 integrands of (3.25), trapezoidal, kept in a ring buffer.

    Each sample adds the integral over its period and drops the periods that started more than
    T ago; the running sum is recomputed from the buffer once per buffer length, so rounding
    does not accumulate over hours of operation.
    """

    def __init__(self, width: float):
        if not width > 0.0:
            raise ValueError(f'window width {width!r} must be positive')
        self.width = width
        self.size = WINDOW_ENTRIES
        self._periods = deque()
        self._sum = [0.0] * WINDOW_ENTRIES
        self._last = None
        self._drops_since_resync = 0

    @property
    def value(self) -> list:
        return self._sum

    def update(self, t: float, dt: float, sample) -> list:
        """Add the sample at time t (the previous one was at t - dt); return the integral."""
        last = self._last
        self._last = sample
        if last is None:
            return self._sum
        half = 0.5 * dt
        increment = [half * (now + before) for now, before in zip(sample, last)]
        periods = self._periods
        periods.append((t - dt, increment))
        total = self._sum
        s0, s1, s2, s3, s4, s5 = total
        i0, i1, i2, i3, i4, i5 = increment
        s0 += i0
        s1 += i1
        s2 += i2
        s3 += i3
        s4 += i4
        s5 += i5
        horizon = t - self.width - 0.5 * dt
        while periods[0][0] < horizon:
            i0, i1, i2, i3, i4, i5 = periods.popleft()[1]
            s0 -= i0
            s1 -= i1
            s2 -= i2
            s3 -= i3
            s4 -= i4
            s5 -= i5
            self._drops_since_resync += 1
        total[:] = (s0, s1, s2, s3, s4, s5)
        if self._drops_since_resync >= len(periods):
            self._resync()
        return self._sum

    def _resync(self):
        self._sum = [math.fsum(increment[index] for _, increment in self._periods)
                     for index in range(self.size)]
        self._drops_since_resync = 0


class AveragingFilter:
    """The filter with averaging (3.26): (F X)' = F' v with F(t) = F0 + t^p - t0^p.

    With p = 1 and t0 = 0, X(t) = (F0 X(t0) + int_0^t v) / (F0 + t): the running mean of v.
    """

    def __init__(self, offset: float, power: float, initial_time: float,
                 size: int = WINDOW_ENTRIES):
        self.offset = offset
        self.power = power
        self.initial_time = initial_time
        self.value = [0.0] * size
        self._weight = offset
        self._last_input = None

    def weight(self, t: float) -> float:
        """F(t) = F0 + t^p - t0^p, so that F(t0) = F0 and F' = p t^(p-1)."""
        return self.offset + t ** self.power - self.initial_time ** self.power

    def update(self, t: float, sample) -> list:
        last = self._last_input
        self._last_input = tuple(sample)
        if last is None:
            self._weight = self.weight(t)
            return self.value
        weight = self.weight(t)
        half_increase = 0.5 * (weight - self._weight)
        previous = self._weight / weight
        half_increase /= weight
        self.value = [previous * value + half_increase * (now + before)
                      for value, now, before in zip(self.value, sample, last)]
        self._weight = weight
        return self.value


def mix(averaged) -> tuple:
    """DREM mixing (3.29) of Y (entries 0-1) and Phi (entries 2-5, row-major).

    Returns (Delta, (Ycal_1, Ycal_2), c) with c = 1 + ||Phi||_F the normalisation.
    """
    y1, y2, a, b, c, d = averaged
    scale = 1.0 + math.sqrt(a * a + b * b + c * c + d * d)
    inverse_square = 1.0 / (scale * scale)
    delta = (a * d - b * c) * inverse_square
    mixed = ((d * y1 - b * y2) * inverse_square, (a * y2 - c * y1) * inverse_square)
    return delta, mixed, scale


def gradient_step(theta_hat, delta: float, mixed, gain: float, dt: float) -> tuple:
    """theta_hat after one period of (3.32) with Delta and Ycal held: exact solution of
    theta' = -gain Delta (Delta theta - Ycal), i.e. a relaxation at rate gain Delta^2."""
    rate = gain * delta * delta * dt
    fraction = 1.0 if rate < 1e-300 else -math.expm1(-rate) / rate
    step = fraction * gain * dt * delta
    return tuple(estimate - step * (delta * estimate - target)
                 for estimate, target in zip(theta_hat, mixed))


class IvDremEstimator:
    """theta_hat = [M_hat, m_hat] from zeta, z, varphi: (3.25), (3.26), (3.29), (3.32)."""

    def __init__(self, window: float, averaging_offset: float, averaging_power: float,
                 initial_time: float, adaptation_gain: float, initial_estimate):
        self.window = SlidingWindowIntegral(window)
        self.averaging = AveragingFilter(averaging_offset, averaging_power, initial_time)
        self.adaptation_gain = adaptation_gain
        self.theta_hat = tuple(float(value) for value in initial_estimate)
        self.delta = 0.0
        self.mixed = (0.0, 0.0)

    def update(self, t: float, dt: float, zeta, z: float, varphi) -> tuple:
        """One sample at time t (previous at t - dt); return the new theta_hat."""
        zeta1, zeta2 = zeta
        varphi1, varphi2 = varphi
        window = self.window.update(t, dt, (
            zeta1 * z, zeta2 * z,
            zeta1 * varphi1, zeta1 * varphi2, zeta2 * varphi1, zeta2 * varphi2))
        averaged = self.averaging.update(t, window)
        self.delta, self.mixed, _ = mix(averaged)
        if dt > 0.0:
            self.theta_hat = gradient_step(self.theta_hat, self.delta, self.mixed,
                                           self.adaptation_gain, dt)
        return self.theta_hat
