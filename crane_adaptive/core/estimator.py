"""
IV-DREM estimator of Section 3.3: (3.24)-(3.32).

Per sample, from the instrument zeta (3.24), z = k/(s+k)[tau] and varphi (3.22):

    vartheta(t) = int_{t-T}^t zeta z ds,   psi(t) = int_{t-T}^t zeta varphi^T ds       (3.25)
    (F Y)' = F' vartheta,  (F Phi)' = F' psi,  F(t) = F0 + t^p - t0^p                    (3.26)
    with forgetting lambda > 0: F(t) = (F0 + t^p - t0^p) e^{lambda (t - t0)}     (D14)
    c = 1 + ||Phi||_F,  Delta = det(Phi) / c^2,  Ycal = adj(Phi) Y / c^2               (3.29)
    theta_hat' = -gamma Delta (Delta theta_hat - Ycal)                                   (3.32)
    theta_hat <- clip(theta_hat, theta_min, theta_max)                  (projection, D10)
    with the consistency gate (D17): (3.32) only while Ycal / Delta lies in the box widened
    by the gate margin, theta_hat held otherwise

(3.26) is written in its integrated form: F Y changes by F' vartheta, which the code
integrates with the trapezoidal rule. (3.29) as printed normalises Phi only; Y must be divided
by the same 1 + ||Phi|| for Ycal = Delta theta + Wcal to hold (docs/derivation.md, D8).
(3.32) is solved exactly over the period with Delta and Ycal held, so the update is stable for
any gamma and period.
"""

from collections import deque
import math
from typing import Sequence

WINDOW_ENTRIES = 6  # vartheta (2) and psi (2 x 2, row-major)
# One value of each of the WINDOW_ENTRIES integrands of (3.25).
Integrands = tuple[float, float, float, float, float, float]


class SlidingWindowIntegral:
    """
    Integrate the 6 integrands of (3.25) over the last T seconds (trapezoidal, ring buffer).

    Each sample adds the integral over its period and drops the periods that started more than
    T ago. Adding and subtracting for hours would let rounding accumulate, so a second sum is
    kept of the periods added since a restart; once every period of the window is such a one,
    it replaces the running sum and restarts. The error stays that of one window's additions,
    at a constant cost per sample (no periodic re-summation of the whole buffer).
    """

    def __init__(self, width: float) -> None:
        if not width > 0.0:
            raise ValueError(f'window width {width!r} must be positive')
        self.width: float = width
        self.size: int = WINDOW_ENTRIES
        # (start time of the period, its integral of the 6 integrands)
        self._periods: deque[tuple[float, list[float]]] = deque()
        self._sum: list[float] = [0.0] * WINDOW_ENTRIES
        self._fresh: list[float] = [0.0] * WINDOW_ENTRIES  # periods added since the restart
        self._older_periods: int = 0  # periods in the buffer added before the restart
        self._last: Integrands = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._has_last: bool = False  # a sample has been seen (self._last is meaningful)

    @property
    def value(self) -> list[float]:
        return self._sum

    def update(self, t: float, dt: float, sample: Integrands) -> list[float]:
        """Add the sample at time t (the previous one was at t - dt); return the integral."""
        last = self._last
        self._last = sample
        if not self._has_last:
            self._has_last = True
            return self._sum
        half = 0.5 * dt
        increment = [half * (new + old) for new, old in zip(sample, last)]
        periods = self._periods
        periods.append((t - dt, increment))
        total = self._sum
        fresh = self._fresh
        for index in range(WINDOW_ENTRIES):
            total[index] += increment[index]
            fresh[index] += increment[index]
        horizon = t - self.width - 0.5 * dt
        while periods and periods[0][0] < horizon:
            dropped = periods.popleft()[1]
            for index in range(WINDOW_ENTRIES):
                total[index] -= dropped[index]
            if self._older_periods > 0:
                self._older_periods -= 1
            else:  # the window shrank past the restart (a longer period): drop it from both
                for index in range(WINDOW_ENTRIES):
                    fresh[index] -= dropped[index]
        if self._older_periods == 0:
            total[:] = fresh
            fresh[:] = [0.0] * WINDOW_ENTRIES
            self._older_periods = len(periods)
        return total


class AveragingFilter:
    """
    The filter with averaging (3.26): (F X)' = F' v with F(t) = F0 + t^p - t0^p.

    With p = 1 and t0 = 0, X(t) = (F0 X(t0) + int_0^t v) / (F0 + t): the running mean of v.

    ``forgetting`` lambda > 0 multiplies F by e^{lambda (t - t0)} (docs/derivation.md, D14):
    X' = (F'/F)(v - X) with F'/F = p t^(p-1) / (F0 + t^p - t0^p) + lambda >= lambda, so old
    samples fade at least as e^{-lambda (t - s)} (bounded memory). It is computed in the
    normalised form, from ratios F(t_{k-1}) / F(t_k) only, so F itself never overflows:
    X_k = r X_{k-1} + (1 - r) (v_k + v_{k-1}) / 2, r = F(t_{k-1}) / F(t_k). lambda = 0 is the
    paper's filter, computed exactly as before.
    """

    def __init__(self, offset: float, power: float, initial_time: float,
                 size: int = WINDOW_ENTRIES, forgetting: float = 0.0) -> None:
        if not forgetting >= 0.0:
            raise ValueError(f'forgetting {forgetting!r} must be non-negative')
        self.offset: float = offset
        self.power: float = power
        self.initial_time: float = initial_time
        self.forgetting: float = forgetting
        self.value: list[float] = [0.0] * size
        self._weight: float = offset
        self._time: float = initial_time
        self._last_input: list[float] | None = None

    def weight(self, t: float) -> float:
        """F(t) = F0 + t^p - t0^p, so that F(t0) = F0 and F' = p t^(p-1) (without forgetting)."""
        return self.offset + math.pow(t, self.power) - math.pow(self.initial_time, self.power)

    def update(self, t: float, sample: Sequence[float]) -> list[float]:
        current = list(sample)
        if len(current) != len(self.value):
            raise ValueError(f'expected {len(self.value)} entries, got {len(current)}')
        last = self._last_input
        self._last_input = current
        if last is None:
            self._weight = self.weight(t)
            self._time = t
            return self.value
        weight = self.weight(t)
        values = self.value
        if self.forgetting > 0.0:
            # r = F(t_{k-1}) / F(t_k) of F = P e^{lambda (t - t0)}: (P_{k-1} / P_k) e^{-lambda h}
            ratio = self._weight / weight * math.exp(-self.forgetting * (t - self._time))
            half_increase = 0.5 * (1.0 - ratio)
            self.value = [ratio * values[index] + half_increase * (current[index] + last[index])
                          for index in range(len(values))]
        else:
            half_increase = 0.5 * (weight - self._weight)
            previous = self._weight / weight
            half_increase /= weight
            self.value = [previous * values[index]
                          + half_increase * (current[index] + last[index])
                          for index in range(len(values))]
        self._weight = weight
        self._time = t
        return self.value


def mix(averaged: Sequence[float]) -> tuple[float, tuple[float, float], float]:
    """
    DREM mixing (3.29) of Y (entries 0-1) and Phi (entries 2-5, row-major).

    Returns (Delta, (Ycal_1, Ycal_2), c) with c = 1 + ||Phi||_F the normalisation.
    """
    y1, y2, a, b, c, d = averaged
    scale = 1.0 + math.sqrt(a * a + b * b + c * c + d * d)
    inverse_square = 1.0 / (scale * scale)
    delta = (a * d - b * c) * inverse_square
    mixed = ((d * y1 - b * y2) * inverse_square, (a * y2 - c * y1) * inverse_square)
    return delta, mixed, scale


def gradient_step(theta_hat: tuple[float, float], delta: float, mixed: tuple[float, float],
                  gain: float, dt: float) -> tuple[float, float]:
    """
    Advance theta_hat by one period of (3.32) with Delta and Ycal held.

    This is the exact solution of theta' = -gain Delta (Delta theta - Ycal), a relaxation at
    rate gain Delta^2 towards Ycal / Delta: stable for any gain and period.
    """
    rate = gain * delta * delta * dt
    fraction = 1.0 if rate < 1e-300 else -math.expm1(-rate) / rate
    step = fraction * gain * dt * delta
    estimate1, estimate2 = theta_hat
    target1, target2 = mixed
    return (estimate1 - step * (delta * estimate1 - target1),
            estimate2 - step * (delta * estimate2 - target2))


def project(theta: tuple[float, float], lower: tuple[float, float],
            upper: tuple[float, float]) -> tuple[float, float]:
    """
    Clip theta onto the box [lower, upper]: the Euclidean projection onto a box.

    With lower[0] = M_min > 0 and lower[1] >= 0, |phi^T theta_hat| = l (M_hat + m_hat sin^2 x3)
    >= l M_min, so the law (3.31) never divides by a vanishing inertia (docs/derivation.md, D10).
    Inside the box it is the identity, so it leaves (3.32) unchanged there.
    """
    mass, payload = theta
    return (min(max(mass, lower[0]), upper[0]), min(max(payload, lower[1]), upper[1]))


def consistent(delta: float, mixed: tuple[float, float], lower: tuple[float, float],
               upper: tuple[float, float], margin: float) -> bool:
    """
    Tell whether the parameter a sample implies, Ycal / Delta, lies in the widened box (D17).

    Ycal = Delta theta + Wcal (3.29), so Ycal / Delta - theta = Wcal / Delta: a theta* outside
    the box [lower, upper] widened by ``margin`` of its width on each side is at least that
    far from any theta in the box, a residual that outweighs the excitation. Delta = 0 (no
    excitation) is not consistent.
    """
    if delta == 0.0:
        return False
    for index in range(2):
        width = upper[index] - lower[index]
        implied = mixed[index] / delta
        if not lower[index] - margin * width <= implied <= upper[index] + margin * width:
            return False
    return True


class IvDremEstimator:
    """
    theta_hat = [M_hat, m_hat] from zeta, z, varphi: (3.25), (3.26), (3.29), (3.32).

    The arguments are keywords, named as the ``controller.*`` parameters they come from.
    ``gate_margin`` (>= 0) turns the consistency gate on (D17): a sample whose Ycal / Delta
    lies outside the projection box widened by that many box widths leaves theta_hat as it is
    (:attr:`gate_open` False, counted in :attr:`gated_updates`); None: no gate, the paper's
    (3.32).
    """

    def __init__(self, *, window: float, averaging_offset: float, averaging_power: float,
                 initial_time: float, adaptation_gain: float,
                 initial_estimate: Sequence[float],
                 lower_bound: Sequence[float] = (-math.inf, -math.inf),
                 upper_bound: Sequence[float] = (math.inf, math.inf),
                 forgetting: float = 0.0, gate_margin: float | None = None) -> None:
        if gate_margin is not None and not gate_margin >= 0.0:
            raise ValueError(f'gate margin {gate_margin!r} must be non-negative (None: no gate)')
        self.window = SlidingWindowIntegral(window)
        self.averaging = AveragingFilter(averaging_offset, averaging_power, initial_time,
                                         forgetting=forgetting)
        self.adaptation_gain: float = adaptation_gain
        low_mass, low_payload = lower_bound
        high_mass, high_payload = upper_bound
        self.lower_bound: tuple[float, float] = (float(low_mass), float(low_payload))
        self.upper_bound: tuple[float, float] = (float(high_mass), float(high_payload))
        mass, payload = initial_estimate
        self.theta_hat: tuple[float, float] = project((float(mass), float(payload)),
                                                      self.lower_bound, self.upper_bound)
        self.delta: float = 0.0
        self.mixed: tuple[float, float] = (0.0, 0.0)
        self.gate_margin: float | None = gate_margin
        self.gate_open: bool = True
        self.gated_updates: int = 0
        self.paused: bool = False  # the fallback (D19) holds theta_hat

    def update(self, t: float, dt: float, zeta: tuple[float, float], z: float,
               varphi: tuple[float, float]) -> tuple[float, float]:
        """One sample at time t (previous at t - dt); return the new theta_hat."""
        zeta1, zeta2 = zeta
        varphi1, varphi2 = varphi
        window = self.window.update(t, dt, (
            zeta1 * z, zeta2 * z,
            zeta1 * varphi1, zeta1 * varphi2, zeta2 * varphi1, zeta2 * varphi2))
        averaged = self.averaging.update(t, window)
        self.delta, self.mixed, _ = mix(averaged)
        margin = self.gate_margin
        if margin is not None:
            self.gate_open = consistent(self.delta, self.mixed, self.lower_bound,
                                        self.upper_bound, margin)
            if not self.gate_open:
                self.gated_updates += 1
        if dt > 0.0 and self.gate_open and not self.paused:
            stepped = gradient_step(self.theta_hat, self.delta, self.mixed,
                                    self.adaptation_gain, dt)
            self.theta_hat = project(stepped, self.lower_bound, self.upper_bound)
        return self.theta_hat
