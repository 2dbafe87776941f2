"""
The set-point generator x_1d (4.35) and the reference model (3.18).

(3.18) as printed, xi_ref' = A_K xi_ref + b0 e1^T K x_1d, settles at xi_ref1 = -x_1d for any
Hurwitz K (its equilibrium solves K1 xi_ref1 + K1 x_1d = 0). The model implemented here is

    xi_ref' = A_K xi_ref - b0 e1^T K x_1d = A0 xi_ref + b0 K^T (xi_ref - e1 x_1d),

whose equilibrium is xi_ref = [x_1d, 0, 0, 0] = xi_d (docs/derivation.md, D4).
"""

import math
from typing import Sequence

from .config import ReferenceParameters
from .transforms import as_state, State, xi_to_state

DISCRETISATION_CACHE_SIZE = 256


class SetpointGenerator:
    """
    x_1d of (4.35): r = A sign(sin(2 pi t / P)), x_1d' = sat_{-R}^{+R}(G (r - x_1d)).

    With ``profile = 'constant'``, r = ``setpoint`` instead of the square wave (the same rate
    limit applies, so a set-point far from x_1d(t0) is approached at most at R m/s).
    Integrated exactly over each period with r taken at the middle of the period (so a switch
    that falls on a sample instant is not decided by the rounding of sin at that instant).

    With ``acceleration_limit`` A > 0, x_1d is instead the double integrator x_1d'' = u,
    |u| <= A, driven to r in the least time with |x_1d'| <= R (docs/derivation.md, D24): the
    bang-bang control of :func:`time_optimal_plan` from the state (x_1d, ``velocity``), which
    is the same plan whenever it is made again along it, so following it over each period is
    the exact solution of the feedback law. G is not used (its linear band, R/G wide, is
    where the braking curve is below G |r - x_1d|, within 2 A / G^2 of r: 0.2 mm at A = 1).
    With ``jerk_limit`` J > 0 as well, x_1d is that motion averaged over the last
    tau = 2 A / J s (a moving average, integrated exactly over the pieces of constant u):
    its speed and acceleration are averages of the planned ones, so within R and A, and its
    jerk is (u(t) - u(t - tau)) / tau, within 2 A / tau = J; it arrives tau later. The
    planned motion starts with a window at rest at ``initial_value``.
    """

    def __init__(self, parameters: ReferenceParameters, initial_time: float = 0.0,
                 initial_value: float = 0.0, initial_velocity: float = 0.0) -> None:
        self.parameters = parameters
        self.constant: bool = parameters.profile == 'constant'
        self.setpoint: float = parameters.setpoint
        self.time: float = initial_time
        self.value: float = initial_value
        self.acceleration_limit: float = parameters.acceleration_limit
        # x_1d' with the acceleration limit (without it x_1d' is not kept)
        self.velocity: float = initial_velocity if self.acceleration_limit > 0.0 else 0.0
        jerk: float = parameters.jerk_limit if self.acceleration_limit > 0.0 else 0.0
        self.window: float = 2.0 * self.acceleration_limit / jerk if jerk > 0.0 else 0.0
        # the planned (acceleration-limited) motion; x_1d itself without the jerk limit
        self.planned: float = initial_value
        self.planned_velocity: float = self.velocity
        # its pieces over the last window: (start time, x, x', u, duration)
        self.pieces: list[tuple[float, float, float, float, float]] = []
        if self.window > 0.0:
            self.velocity = 0.0  # the average over a window at rest
            self.pieces.append((initial_time - self.window, initial_value, 0.0, 0.0,
                                self.window))

    def target(self, t: float) -> float:
        """r(t): the square wave of (4.35), or the constant set-point."""
        if self.constant:
            return self.setpoint
        return self.square_wave(t)

    def square_wave(self, t: float) -> float:
        """r(t) = A sign(sin(2 pi t / P))."""
        period: float = self.parameters.period
        amplitude: float = self.parameters.amplitude
        phase = (t / period) % 1.0
        if phase == 0.0 or phase == 0.5:
            return 0.0
        return amplitude if phase < 0.5 else -amplitude

    def advance(self, dt: float) -> float:
        """Integrate x_1d over [t, t + dt]; return x_1d(t + dt)."""
        if self.acceleration_limit > 0.0:
            return self._advance_limited(dt)
        gain: float = self.parameters.gain
        rate: float = self.parameters.rate_limit
        target = self.target(self.time + 0.5 * dt)
        error = target - self.value
        linear_band = rate / gain
        ramp_time = max(0.0, (abs(error) - linear_band) / rate)
        if ramp_time >= dt:
            self.value += math.copysign(rate * dt, error)
        else:
            if ramp_time > 0.0:
                error = math.copysign(linear_band, error)
            self.value = target - error * math.exp(-gain * (dt - ramp_time))
        self.time += dt
        return self.value

    def _advance_limited(self, dt: float) -> float:
        """Follow the time-optimal plan to r over [t, t + dt] (D24); return x_1d(t + dt)."""
        target = self.target(self.time + 0.5 * dt)
        value, velocity = self.planned, self.planned_velocity
        plan = time_optimal_plan(target - value, velocity, self.parameters.rate_limit,
                                 self.acceleration_limit)
        remaining = dt
        arrived = True  # the plan ends within the period (or is empty: at rest on r)
        for index, (acceleration, duration) in enumerate(plan):
            step = min(duration, remaining)
            self._record(self.time + dt - remaining, value, velocity, acceleration, step)
            value += (velocity + 0.5 * acceleration * step) * step
            velocity += acceleration * step
            remaining -= step
            if duration > step or (remaining == 0.0 and index < len(plan) - 1):
                arrived = False
                break
        if arrived:  # at rest on r: exactly, not up to the rounding of the plan
            value, velocity = target, 0.0
            if remaining > 0.0:
                self._record(self.time + dt - remaining, value, 0.0, 0.0, remaining)
        self.planned, self.planned_velocity = value, velocity
        self.time += dt
        if self.window > 0.0:
            self.value, self.velocity = self._average()
        else:
            self.value, self.velocity = value, velocity
        return self.value

    def _record(self, start: float, value: float, velocity: float, acceleration: float,
                duration: float) -> None:
        """Keep a piece of the planned motion (with the jerk limit), merged with a like one."""
        if self.window <= 0.0 or duration <= 0.0:
            return
        if self.pieces:  # the same u from the same speed on: one piece
            first, x, v, u, length = self.pieces[-1]
            if u == acceleration and abs(v + u * length - velocity) <= 1e-9 * (1.0 + abs(v)):
                self.pieces[-1] = (first, x, v, u, length + duration)
                return
        self.pieces.append((start, value, velocity, acceleration, duration))

    def _average(self) -> tuple[float, float]:
        """Return the planned motion's mean over [t - tau, t] and its rate, the mean speed."""
        begin = self.time - self.window
        while len(self.pieces) > 1 and self.pieces[0][0] + self.pieces[0][4] <= begin:
            self.pieces.pop(0)
        start, x, v, u, _ = self.pieces[0]
        if len(self.pieces) == 1 and u == 0.0 and v == 0.0:
            return x, 0.0  # at rest over the whole window: exactly there
        total = 0.0
        for start, x, v, u, length in self.pieces:
            low = max(0.0, begin - start)
            high = min(length, self.time - start)
            if high > low:
                total += x * (high - low) + 0.5 * v * (high * high - low * low) + \
                    u * (high * high * high - low * low * low) / 6.0
        start, x, v, u, _ = self.pieces[0]
        since = max(0.0, begin - start)
        then = x + (v + 0.5 * u * since) * since
        return total / self.window, (self.planned - then) / self.window


def time_optimal_plan(error: float, velocity: float, rate: float,
                      acceleration: float) -> list[tuple[float, float]]:
    """
    Return the fastest way from (0, ``velocity``) to rest at ``error``: [(u, duration), ...].

    The double integrator x'' = u, |u| <= ``acceleration`` A, |x'| <= ``rate`` R (once it is
    within R) (D24): accelerate towards the side s of the switching function
    error - v |v| / (2 A), to the peak speed sqrt(A s error + v^2 / 2) or R, cruise at R if
    reached, brake at A to rest on ``error``. At most three segments; none at rest on it.
    """
    switching = error - velocity * abs(velocity) / (2.0 * acceleration)
    if switching == 0.0 and velocity == 0.0:
        return []
    side = 1.0 if switching > 0.0 or (switching == 0.0 and velocity > 0.0) else -1.0
    speed = side * velocity  # along the side the plan moves to
    distance = side * error
    peak = math.sqrt(max(0.0, acceleration * distance + 0.5 * speed * speed))
    top = min(peak, rate)
    first = abs(top - speed) / acceleration
    braking = top / acceleration
    cruise = distance - 0.5 * (speed + top) * first - 0.5 * top * braking
    plan: list[tuple[float, float]] = []
    if first > 0.0:
        plan.append((math.copysign(acceleration, side * (top - speed)), first))
    if top < peak and cruise > 0.0:
        plan.append((0.0, cruise / top))
    plan.append((-side * acceleration, braking))
    return plan


def move_time(distance: float, rate: float, acceleration: float = 0.0,
              jerk: float = 0.0) -> float:
    """
    Return how long x_1d takes to move ``distance`` from rest to rest (D24).

    At the rate limit R alone (``acceleration`` 0: the ramp of (4.35), its exponential end
    aside) |distance| / R; with the acceleration limit A, |distance| / R + R / A if it reaches
    R (|distance| >= R^2 / A), else 2 sqrt(|distance| / A); with the jerk limit J too, the
    average's window 2 A / J more.
    """
    length = abs(distance)
    if acceleration <= 0.0:
        return length / rate
    smoothing = 2.0 * acceleration / jerk if jerk > 0.0 else 0.0
    if length >= rate * rate / acceleration:
        return length / rate + rate / acceleration + smoothing
    return 2.0 * math.sqrt(length / acceleration) + smoothing


TAYLOR_ORDER = 12  # with ||A h|| <= 1/2 after scaling: truncation error < 0.5^13 / 13! = 2e-14
SIZE = 5  # the augmented state [xi_ref, x_1d]


def augmented_exponential(gains: tuple[float, float, float, float], dt: float) -> list[float]:
    """
    Return exp(A dt) of the augmented reference model as [Phi row-major (16), Gamma (4)].

    A = [[A_K, -b0 K1], [0, 0]] (5 x 5, A_K = A0 + b0 K^T): Phi = exp(A_K dt), Gamma the
    response to x_1d held over dt. Scaling and squaring with a Taylor series in plain floats,
    each term multiplied by the sparse A directly: a wall-clock node meets a new period nearly
    every sample, and scipy's expm costs 85 us per call on one BLAS thread (milliseconds on a
    busy BLAS thread pool). Agrees with scipy.linalg.expm to 1e-13 (test_reference.py).
    """
    k1, k2, k3, k4 = gains
    # ||A dt||_1, the largest column sum, bounds the spectral radius
    norm = abs(dt) * max(abs(k1), 1.0 + abs(k2), 1.0 + abs(k3), 1.0 + abs(k4), abs(k1))
    squarings = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    step = dt * 0.5 ** squarings
    result = [0.0] * (SIZE * SIZE)
    term = [0.0] * (SIZE * SIZE)
    for index in range(SIZE):
        result[index * SIZE + index] = 1.0
        term[index * SIZE + index] = 1.0
    for order in range(1, TAYLOR_ORDER + 1):
        term = _times_generator(term, step / order, k1, k2, k3, k4)
        for index in range(SIZE * SIZE):
            result[index] += term[index]
    for _ in range(squarings):
        result = _multiply(result, result)
    return [result[row * SIZE + column] for row in range(4) for column in range(4)] + \
        [result[row * SIZE + 4] for row in range(4)]


def _times_generator(x: list[float], h: float, k1: float, k2: float, k3: float,
                     k4: float) -> list[float]:
    """Return x A h for the augmented A (ones above the diagonal, K^T and -K1 in row 4)."""
    product = [0.0] * (SIZE * SIZE)
    for row in range(SIZE):
        at = row * SIZE
        pivot = x[at + 3] * h  # x[row, 3]: the row that meets K
        product[at] = pivot * k1
        product[at + 1] = x[at] * h + pivot * k2
        product[at + 2] = x[at + 1] * h + pivot * k3
        product[at + 3] = x[at + 2] * h + pivot * k4
        product[at + 4] = -pivot * k1
    return product


def _multiply(left: list[float], right: list[float]) -> list[float]:
    product = [0.0] * (SIZE * SIZE)
    for row in range(SIZE):
        for column in range(SIZE):
            total = 0.0
            for inner in range(SIZE):
                total += left[row * SIZE + inner] * right[inner * SIZE + column]
            product[row * SIZE + column] = total
    return product


class ReferenceModel:
    """
    xi_ref' = A_K xi_ref - b0 K1 x_1d ((3.18) with the sign corrected), x_1d held per period.

    Discretised exactly (matrix exponential of the augmented system,
    :func:`augmented_exponential`) for each sample period; the last DISCRETISATION_CACHE_SIZE
    periods are kept, so a repeated period costs no new exponential.
    ``state_estimate`` gives x_ref = T^-1(S^-1(xi_ref)) for the instrument (3.24).
    """

    def __init__(self, gains: Sequence[float], cable_length: float, gravity: float) -> None:
        self.gains: State = as_state(gains)
        self.cable_length: float = cable_length
        self.gravity: float = gravity
        self.state: State = (0.0, 0.0, 0.0, 0.0)
        # NaN: no period yet (dt != NaN always holds, so the first advance discretises).
        self._period: float = math.nan
        self._transition: tuple[State, State, State, State] = (
            self.state, self.state, self.state, self.state)
        self._input: State = self.state
        self._cache: dict[float, tuple[tuple[State, State, State, State], State]] = {}

    def reset(self, xi: Sequence[float]) -> None:
        self.state = as_state(xi)

    def _discretise(self, dt: float) -> None:
        cached = self._cache.get(dt)
        if cached is not None:
            self._transition, self._input = cached
            self._period = dt
            return
        k1, k2, k3, k4 = self.gains
        exponential = augmented_exponential((k1, k2, k3, k4), dt)
        rows = [exponential[4 * row:4 * row + 4] for row in range(4)]
        self._transition = (as_state(rows[0]), as_state(rows[1]), as_state(rows[2]),
                            as_state(rows[3]))
        self._input = as_state(exponential[16:20])
        self._period = dt
        if len(self._cache) >= DISCRETISATION_CACHE_SIZE:
            self._cache.clear()
        self._cache[dt] = (self._transition, self._input)

    def advance(self, setpoint: float, dt: float) -> State:
        """Integrate over one period with x_1d = ``setpoint`` held; return xi_ref."""
        if dt != self._period:
            self._discretise(dt)
        s1, s2, s3, s4 = self.state
        (a11, a12, a13, a14), (a21, a22, a23, a24), (a31, a32, a33, a34), \
            (a41, a42, a43, a44) = self._transition
        b1, b2, b3, b4 = self._input
        self.state = (a11 * s1 + a12 * s2 + a13 * s3 + a14 * s4 + b1 * setpoint,
                      a21 * s1 + a22 * s2 + a23 * s3 + a24 * s4 + b2 * setpoint,
                      a31 * s1 + a32 * s2 + a33 * s3 + a34 * s4 + b3 * setpoint,
                      a41 * s1 + a42 * s2 + a43 * s3 + a44 * s4 + b4 * setpoint)
        return self.state

    def state_estimate(self) -> State:
        """x_ref = T^-1(S^-1(xi_ref)) (3.24)."""
        return xi_to_state(self.state, self.cable_length, self.gravity)
