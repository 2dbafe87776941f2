"""
The crane beyond (2.1): heavy rope, hook and rigging, lagging drive, friction, wind (D22).

A heavy rope of lumped links, a hook and rigging, a lagging and rate-limited drive, trolley
friction with stick-slip and wind on the payload (docs/derivation.md, D22). The plant's
structure is ``config.plant`` (:class:`PlantParameters`); the controller's model stays (2.1).
:class:`StructuredPlant` has the interface :class:`PlantSimulator` uses of :class:`CranePlant`
(``state``, ``step(force, dt)``, ``time``, ``crane``, ``disturbance``,
``filtered_disturbance``), so the simulator and the plant node run it unchanged. With every
part off (:func:`is_paper_model`) the simulator keeps :class:`CranePlant` instead.

The mechanics: a trolley (q1) carrying a chain of n rigid massless links of absolute angles
phi_i from the vertical, with point masses at their lower ends (:class:`Chain`):

    M(phi) [q1'', phi''] = Q - c(phi, phi') - G(phi)

with M_00 = M_total, M_0j = mu_j l_j cos phi_j, M_jk = mu_max(j,k) l_j l_k cos(phi_j - phi_k),
c_0 = -sum_j mu_j l_j sin phi_j phi_j'^2, c_j = sum_k mu_max(j,k) l_j l_k sin(phi_j - phi_k)
phi_k'^2, G_j = g mu_j l_j sin phi_j and mu_j the mass at or below node j; the rope's bending
(plant.rope_joint_damping c_b, rope_joint_stiffness k_b at the joints between rope links, and
plant.hook_joint_damping at the hook's joint to the rigging: :func:`joint_coefficients`) adds
-L_c phi' - L_k phi to Q_phi, L_c and L_k the joints' weighted Laplacians
(:func:`weighted_laplacian`). The n + 1
equations are solved per RK4 stage by the compiled path (:mod:`.chain_kernel`, numba: the
substeps of a period in one call, the step refined where the chain's fastest mode in its state
needs it);
:meth:`StructuredPlant.accelerations` is the same in numpy, the reference it is tested against.
Plain Python, not compiled by mypyc (benchmarks/bench_plant_structure.py: the cost).
"""

from dataclasses import dataclass, replace
import math
from types import ModuleType
from typing import Sequence

import numpy as np
from scipy.linalg.lapack import dposv

from .config import CraneParameters, PlantParameters
from .model import Disturbance
from .transforms import State

# The RK4 substep is also kept below STABILITY / omega_max, omega_max the fastest mode of the
# chain hanging at rest (RK4 is stable up to h omega = 2.83; at 1 it loses (h omega)^6 / 144
# of that mode's energy per substep). A light rope under a heavy payload is stiff.
STABILITY = 1.0
# ... and where the chain's fastest mode in its current state (its tensions: a whip, a snatch)
# reaches REFINE / h, the rest of the period goes on at STABILITY / omega (D22). Between the
# two the grid of the rest state is kept: a swinging chain's tensions, and so omega, change by
# some tens of per cent without refinement, and its results are those of the fixed grid.
REFINE = 2.0


def compiled_path() -> ModuleType:
    """
    Return :mod:`.chain_kernel`, imported on first use.

    Importing numba takes about a second: a run on (2.1), the plant node on (2.1) and the
    command line's other commands do not pay it.
    """
    from . import chain_kernel
    return chain_kernel


def is_paper_model(plant: PlantParameters) -> bool:
    """
    Tell whether the plant is (2.1): one massless rope, no hook, an ideal drive, no friction.

    The rope may still differ in length from crane.cable_length (plant.cable_length, and
    rigging without a hook, which only lengthens it): that is (2.1) with another l.
    """
    return (plant.cable_mass == 0.0 and plant.hook_mass == 0.0
            and plant.drive_time_constant == 0.0 and plant.drive_rate_limit == 0.0
            and plant.viscous_friction == 0.0 and plant.coulomb_friction == 0.0
            and plant.static_friction == 0.0
            and plant.wind_mean == 0.0 and plant.wind_gust_std == 0.0)


def rope_length(crane: CraneParameters, plant: PlantParameters) -> float:
    """Return the plant's rope from trolley to hook: plant.cable_length, or crane's if 0."""
    return plant.cable_length if plant.cable_length > 0.0 else crane.cable_length


def paper_crane(crane: CraneParameters, plant: PlantParameters) -> CraneParameters:
    """Return the crane (2.1) of a plant that :func:`is_paper_model`: ``crane`` with its rope."""
    length = rope_length(crane, plant) + plant.rigging_length
    return crane if length == crane.cable_length else replace(crane, cable_length=length)


@dataclass(frozen=True)
class Chain:
    """
    The pendulum hanging from the trolley: links with point masses at their lower ends.

    Link i (from the top) of length ``lengths[i]`` carries ``masses[i]`` at its lower end; the
    payload is the last node. ``trolley_mass`` includes the rope's top half-segment. The first
    ``rope_links`` links are the rope: the joints between them bend (D22, rope bending); the
    rest (the rigging) hangs from the hook freely.
    """

    trolley_mass: float
    lengths: tuple
    masses: tuple
    rope_links: int = 1  # the first links are the rope's (their joints bend, D22)

    @property
    def links(self) -> int:
        """Return the number of links n."""
        return len(self.lengths)


def build_chain(crane: CraneParameters, plant: PlantParameters) -> Chain:
    """
    Lump the rope, hook, rigging and payload into a :class:`Chain` (D22).

    The rope (:func:`rope_length`, ``plant.cable_mass``) is ``plant.cable_links`` equal links;
    node k = 1..n at the lower end of link k carries cable_mass/n, the last cable_mass/(2n),
    and the trolley the top half-segment cable_mass/(2n). The hook adds ``hook_mass`` to the
    rope's end; ``rigging_length`` > 0 hangs the payload from it by one more link, else the
    payload is lumped there too. A node without mass (a massless rope, no hook) joins the
    links on either side into one: a massless joint under tension is straight.
    """
    rope = rope_length(crane, plant)
    count = plant.links if plant.cable_mass > 0.0 else 1
    segment = plant.cable_mass / count
    lengths = [rope / count] * count
    masses = [segment] * (count - 1) + [0.5 * segment + plant.hook_mass]
    if plant.rigging_length > 0.0:
        lengths.append(plant.rigging_length)
        masses.append(crane.payload_mass)
    else:
        masses[-1] += crane.payload_mass
    joined_lengths: list = []
    joined_masses: list = []
    carried = 0.0
    for length, mass in zip(lengths, masses):
        carried += length
        if mass > 0.0:
            joined_lengths.append(carried)
            joined_masses.append(mass)
            carried = 0.0
    # a heavy rope's nodes all have mass, so its links are the chain's first count, unjoined
    return Chain(crane.trolley_mass + 0.5 * segment, tuple(joined_lengths),
                 tuple(joined_masses), count)


def bends(plant: PlantParameters) -> bool:
    """Tell whether a joint has bending damping or stiffness (D22, rope bending)."""
    return plant.rope_joint_damping > 0.0 or plant.rope_joint_stiffness > 0.0 \
        or plant.hook_joint_damping > 0.0


def joint_coefficients(chain: Chain, plant: PlantParameters) -> tuple:
    """
    Return (damping, stiffness), one per joint between links i and i + 1 (n - 1 each).

    The rope's joints have plant.rope_joint_damping and rope_joint_stiffness; the joint at the
    hook, between the rope's last link and the rigging (there only with a hook and rigging),
    has plant.hook_joint_damping and no stiffness (D22, rope bending).
    """
    joints = chain.links - 1
    damping, stiffness = np.zeros(joints), np.zeros(joints)
    rope_joints = chain.rope_links - 1
    damping[:rope_joints] = plant.rope_joint_damping
    stiffness[:rope_joints] = plant.rope_joint_stiffness
    if joints > rope_joints:
        damping[rope_joints] = plant.hook_joint_damping
    return damping, stiffness


def weighted_laplacian(coefficients: np.ndarray) -> np.ndarray:
    """
    Return sum_i c_i e_i e_i^T, e_i = u_{i+1} - u_i: the joints' torques on the links' angles.

    D = 1/2 sum_i c_i (phi_{i+1}' - phi_i')^2 = 1/2 phi'^T L_c phi', so -L_c phi' is the
    generalised force (and with the stiffnesses, -L_k phi of V = 1/2 phi^T L_k phi).
    """
    links = len(coefficients) + 1
    laplacian = np.zeros((links, links))
    for joint, coefficient in enumerate(coefficients):
        laplacian[joint:joint + 2, joint:joint + 2] += coefficient * np.array(
            [[1.0, -1.0], [-1.0, 1.0]])
    return laplacian


class Drive:
    """
    The drive force F behind the held command u: F' = sat((u - F) / T, R), solved exactly.

    T = ``time_constant`` (0: none), R = ``rate_limit`` (0: none). Over a control period u is
    held, so F(tau) is a ramp at +-R until |u - F| = R T, then u - sign R T e^{-(tau - t_r)/T}
    (with T = 0: the ramp, then u; with R = 0: the exponential from the start).
    """

    def __init__(self, time_constant: float, rate_limit: float, force: float = 0.0) -> None:
        self.time_constant = time_constant
        self.rate_limit = rate_limit
        self.force = force  # at the start of the period
        self._command = force
        self._sign = 0.0
        self._ramp_time = 0.0
        self._gap = 0.0  # |u - F| where the exponential starts

    @property
    def ideal(self) -> bool:
        """Tell whether the force is the command itself (no lag, no rate limit)."""
        return self.time_constant == 0.0 and self.rate_limit == 0.0

    def command(self, command: float) -> None:
        """Hold ``command`` from now (tau = 0) on."""
        self._command = command
        gap = command - self.force
        distance = abs(gap)
        self._sign = math.copysign(1.0, gap)
        time_constant, rate = self.time_constant, self.rate_limit
        if rate > 0.0 and distance > rate * time_constant:
            self._ramp_time = (distance - rate * time_constant) / rate
            self._gap = rate * time_constant
        else:
            self._ramp_time = 0.0
            self._gap = distance

    @property
    def held(self) -> tuple:
        """Return the period's drive as :func:`~.chain_kernel.drive_force` takes it."""
        return (self.force, self._command, self._sign, self.rate_limit, self._ramp_time,
                self._gap, self.time_constant)

    def force_at(self, tau: float) -> float:
        """Return F(tau), tau seconds after :meth:`command`."""
        return compiled_path().drive_force(tau, *self.held)

    def impulse(self, tau: float) -> float:
        """Return the integral of F over [0, tau]."""
        if self.ideal:
            return self._command * tau
        ramp = min(tau, self._ramp_time)
        total = self.force * ramp + 0.5 * self._sign * self.rate_limit * ramp * ramp
        rest = tau - ramp
        if rest > 0.0:
            total += self._command * rest
            if self.time_constant > 0.0:
                total -= self._sign * self._gap * self.time_constant * (
                    1.0 - math.exp(-rest / self.time_constant))
        return total

    def finish(self, tau: float) -> None:
        """End the period after ``tau`` seconds: F(tau) is the next period's start."""
        self.force = self.force_at(tau)


class Wind:
    """
    The horizontal wind force on the payload: mean + gust, held over each control period.

    The gust is seeded white noise through a first-order low-pass of time constant T_g, exactly
    discretised on the sample grid: g_{k+1} = a g_k + sqrt(1 - a^2) sigma n_k, a = e^{-h/T_g},
    n_k ~ N(0, 1), g_0 ~ N(0, sigma^2): stationary from the start, std sigma, correlation
    e^{-|t - s| / T_g}.
    """

    def __init__(self, mean: float, gust_std: float, time_constant: float, seed: int) -> None:
        self.mean = mean
        self.gust_std = gust_std
        self.time_constant = time_constant
        self.random = np.random.default_rng(seed)
        self.gust = gust_std * float(self.random.standard_normal()) if gust_std > 0.0 else 0.0

    @property
    def force(self) -> float:
        """Return the force over the current period [N]."""
        return self.mean + self.gust

    def advance(self, period: float) -> None:
        """Move to the next sample, ``period`` seconds on."""
        if self.gust_std > 0.0:
            decay = math.exp(-period / self.time_constant)
            self.gust = decay * self.gust + math.sqrt(1.0 - decay * decay) * self.gust_std \
                * float(self.random.standard_normal())


def wind_from(plant: PlantParameters) -> Wind:
    """Return the :class:`Wind` of ``plant`` (seeded by plant.wind_seed)."""
    return Wind(plant.wind_mean, plant.wind_gust_std, plant.wind_gust_time_constant,
                int(plant.wind_seed))


def _wind_key(plant: PlantParameters) -> tuple:
    return (plant.wind_mean, plant.wind_gust_std, plant.wind_gust_time_constant,
            plant.wind_seed)


def _solve(matrix: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Solve M x = right by Cholesky (M, a mass matrix, is symmetric positive definite)."""
    _, solution, info = dposv(matrix, right)
    if info != 0:
        raise ValueError(f'the mass matrix is not positive definite (LAPACK dposv: {info})')
    return solution


class StructuredPlant:
    """
    The crane of ``plant`` (a :class:`Chain` with drive, friction and wind), by fixed-step RK4.

    The interface of :class:`CranePlant`: ``state`` is (q1, q1', phi_1, phi_1'), the rope's
    angle at the trolley (what the sensor measures); ``angles`` and ``rates`` hold every link.
    ``initial_state``'s q2, q2' set every link (a rigid initial sway). Each ``step`` is split
    into ceil(dt / h_max) substeps, h_max the smaller of ``max_step`` and
    :data:`STABILITY` / omega_max, refined where the chain's state needs it (:data:`REFINE`);
    the disturbance tau_d (on the trolley) and the drive force are evaluated at every stage
    time, the wind is held over the step. ``applied_force`` is the
    drive's force on the trolley averaged over the last step (its impulse / dt; friction not
    included). w = k/(s+k)[tau_d] is integrated alongside as by :class:`CranePlant`.
    ``crane.payload_mass`` is the payload node's (a payload step changes it).
    """

    def __init__(self, crane: CraneParameters, plant: PlantParameters,
                 disturbance: Disturbance, initial_state: Sequence[float], max_step: float,
                 filter_gain: float = 1.0, initial_time: float = 0.0) -> None:
        self.crane = crane
        self.parameters = plant
        self.disturbance = disturbance
        self.max_step: float = max_step
        self.filter_gain: float = filter_gain
        self.time: float = initial_time
        self.filtered_disturbance: float = 0.0
        self.applied_force: float = 0.0
        self.drive = Drive(plant.drive_time_constant, plant.drive_rate_limit)
        self.wind = wind_from(plant)
        self.refinements: int = 0  # grids refined by the fastest mode of the state (step)
        self._built: tuple = ()
        self._prepare()
        q1, dq1, q2, dq2 = (float(value) for value in initial_state)
        if not abs(q2) < 0.5 * math.pi:
            raise ValueError(f'initial swing angle {q2!r} outside (-pi/2, pi/2)')
        self._y = self._state_vector(q1, dq1, q2, dq2)

    def _state_vector(self, q1: float, dq1: float, angle: float, rate: float) -> np.ndarray:
        """Return y = [q1, phi_1..phi_n, q1', phi_1'..phi_n'] with every link at angle, rate."""
        links = self.chain.links
        y = np.empty(2 * links + 2)
        y[0], y[1:links + 1], y[links + 1], y[links + 2:] = q1, angle, dq1, rate
        return y

    # -- the state: y = [q1, phi_1..phi_n, q1', phi_1'..phi_n'] ------------------------------
    @property
    def position(self) -> float:
        """Return the trolley's position q1 [m]."""
        return float(self._y[0])

    @position.setter
    def position(self, value: float) -> None:
        self._y[0] = value

    @property
    def velocity(self) -> float:
        """Return the trolley's velocity q1' [m/s]."""
        return float(self._y[self.chain.links + 1])

    @velocity.setter
    def velocity(self, value: float) -> None:
        self._y[self.chain.links + 1] = value

    @property
    def angles(self) -> np.ndarray:
        """Return every link's angle from the vertical phi_1..phi_n [rad] (a copy)."""
        return self._y[1:self.chain.links + 1].copy()

    @angles.setter
    def angles(self, values: np.ndarray) -> None:
        self._y[1:self.chain.links + 1] = values

    @property
    def rates(self) -> np.ndarray:
        """Return every link's rate phi_1'..phi_n' [rad/s] (a copy)."""
        return self._y[self.chain.links + 2:].copy()

    @rates.setter
    def rates(self, values: np.ndarray) -> None:
        self._y[self.chain.links + 2:] = values

    # -- the model -------------------------------------------------------------------------
    def _prepare(self) -> None:
        """(Re)build the chain's constant arrays when the crane or the parameters changed."""
        key = (self.crane, self.parameters)
        if self._built == key:
            return
        self._built = key
        plant = self.parameters
        chain = build_chain(self.crane, plant)
        self.chain = chain
        lengths = np.array(chain.lengths)
        masses = np.array(chain.masses)
        below = np.cumsum(masses[::-1])[::-1]  # mu_j: the mass at or below node j
        index = np.arange(chain.links)
        self._lengths = lengths
        self._moments = below * lengths  # mu_j l_j
        self._inertia = below[np.maximum.outer(index, index)] * np.outer(lengths, lengths)
        self._total_mass = chain.trolley_mass + float(masses.sum())
        self._gravity = self.crane.gravity
        self._viscous = plant.viscous_friction
        self._coulomb = plant.coulomb_friction
        self._static = plant.breakaway_friction
        self._stick_velocity = plant.stick_velocity
        self._friction = self._viscous > 0.0 or self._coulomb > 0.0 or self._static > 0.0
        self._unit = np.zeros(chain.links + 1)
        self._unit[0] = 1.0
        self._bends = bends(plant)
        joint_damping, joint_stiffness = joint_coefficients(chain, plant)
        self._bending_damping = weighted_laplacian(joint_damping)  # L_c
        self._bending_stiffness = weighted_laplacian(joint_stiffness)  # L_k
        # without bending the kernel sees no joints: its arithmetic is the unbent plant's
        joints = chain.links - 1 if self._bends else 0
        self.fastest_mode = self._fastest_mode()
        self._kernel = (lengths, self._moments, self._inertia, masses, self._total_mass,
                        self._gravity, self._friction, self._viscous, self._coulomb,
                        self._static, self._stick_velocity, self._viscous / chain.trolley_mass,
                        chain.trolley_mass, joints, joint_damping, joint_stiffness)

    def mass_matrix(self, angles: np.ndarray) -> np.ndarray:
        """Return M(phi), (n + 1) x (n + 1), rows and columns [q1, phi_1..phi_n]."""
        sine, cosine = np.sin(angles), np.cos(angles)
        links = len(angles)
        matrix = np.empty((links + 1, links + 1))
        matrix[0, 0] = self._total_mass
        matrix[0, 1:] = matrix[1:, 0] = self._moments * cosine
        matrix[1:, 1:] = self._inertia * (np.outer(cosine, cosine) + np.outer(sine, sine))
        return matrix

    def _fastest_mode(self) -> float:
        """
        omega_max [rad/s] of the chain hanging at rest, the trolley free: max |lambda|.

        The stiffness is gravity's and the rope's bending stiffness k_b L (D22: it only adds,
        so no mode gets slower); with bending damping c_b L the eigenvalues lambda of the
        linearised first-order system, whose largest |lambda| is sqrt(k/m) of the fastest
        mode while it is underdamped and up to c/m (a fast real decay) once overdamped: RK4's
        stability bound h |lambda| < 2.8 holds for either.
        """
        links = self.chain.links
        stiffness = np.zeros((links + 1, links + 1))
        stiffness[1:, 1:] = np.diag(self._gravity * self._moments)
        stiffness[1:, 1:] += self._bending_stiffness
        mass = self.mass_matrix(np.zeros(links))
        if not np.any(self._bending_damping):
            squares = np.linalg.eigvals(np.linalg.solve(mass, stiffness))
            return math.sqrt(max(float(np.max(squares.real)), 0.0))
        damping = np.zeros((links + 1, links + 1))
        damping[1:, 1:] = self._bending_damping
        size = links + 1
        system = np.zeros((2 * size, 2 * size))
        system[:size, size:] = np.eye(size)
        system[size:, :size] = -np.linalg.solve(mass, stiffness)
        system[size:, size:] = -np.linalg.solve(mass, damping)
        return float(np.max(np.abs(np.linalg.eigvals(system))))

    def _equations(self, angles: np.ndarray, rates: np.ndarray, push: float,
                   wind: float) -> tuple[np.ndarray, np.ndarray]:
        """
        Return M(phi) and Q - c - G: the right-hand side without the trolley friction.

        Q_phi includes the rope's bending, -c_b L phi' - k_b L phi (D22, rope bending).
        """
        sine, cosine = np.sin(angles), np.cos(angles)
        phase = cosine + 1j * sine
        relative = phase[:, None] * phase.conj()  # cos(phi_j - phi_k) + i sin(phi_j - phi_k)
        inertia, moments = self._inertia, self._moments
        links = len(angles)
        matrix = np.empty((links + 1, links + 1))
        matrix[0, 0] = self._total_mass
        matrix[0, 1:] = matrix[1:, 0] = moments * cosine
        matrix[1:, 1:] = inertia * relative.real
        squared = rates * rates
        right = np.empty(links + 1)
        right[0] = push + wind + float(np.dot(moments * sine, squared))
        right[1:] = -(inertia * relative.imag) @ squared - self._gravity * moments * sine \
            + wind * self._lengths * cosine
        if self._bends:
            right[1:] -= self._bending_damping @ rates + self._bending_stiffness @ angles
        return matrix, right

    def accelerations(self, angles: np.ndarray, rates: np.ndarray, velocity: float,
                      push: float, wind: float) -> np.ndarray:
        """
        Return [q1'', phi_1''..phi_n''] under the trolley force ``push`` and the wind ``wind``.

        ``push`` is the drive's force plus tau_d, ``wind`` the horizontal force on the payload;
        the trolley friction at the trolley velocity ``velocity`` is added (Karnopp, D22).
        """
        matrix, right = self._equations(angles, rates, push, wind)
        if not self._friction:
            return _solve(matrix, right)
        # M [a, b] = [right, e_0]: the accelerations are a + f b for a friction force f.
        solved = _solve(matrix, np.column_stack((right, self._unit)))
        free, unit = solved[:, 0], solved[:, 1]
        if abs(velocity) < self._stick_velocity:
            holding = -free[0] / unit[0]  # the force that makes q1'' = 0 (Karnopp)
            friction = max(-self._static, min(self._static, holding))
        else:
            friction = -math.copysign(self._coulomb, velocity) - self._viscous * velocity
        return free + friction * unit

    def holds(self, angles: np.ndarray, rates: np.ndarray, push: float, wind: float) -> bool:
        """Tell whether static friction can hold the trolley still (q1'' = 0) here."""
        matrix, right = self._equations(angles, rates, push, wind)
        solved = _solve(matrix, np.column_stack((right, self._unit)))
        return abs(float(solved[0, 0] / solved[0, 1])) <= self._static

    def compiled_rates(self, push: float = 0.0) -> tuple[np.ndarray, float]:
        """
        Return the compiled path's y' and fastest mode omega [rad/s] in the current state.

        y = [q1, phi, q1', phi'] under the trolley force ``push`` and the current wind: what
        :meth:`step` integrates, beside :meth:`accelerations` (numpy, the reference).
        """
        self._prepare()
        return compiled_path().rates(self._y, push, self.wind.force, *self._kernel)

    def reference_rates(self, y: np.ndarray, push: float, wind: float) -> np.ndarray:
        """Return y' of y = [q1, phi, q1', phi'] by numpy (:meth:`accelerations`)."""
        links = self.chain.links
        accelerations = self.accelerations(y[1:links + 1], y[links + 2:], float(y[links + 1]),
                                           push, wind)
        return np.concatenate((y[links + 1:], accelerations))

    # -- stepping --------------------------------------------------------------------------
    def step(self, force: float, dt: float) -> State:
        """
        Advance by ``dt`` with the command ``force`` held on the drive; return the state.

        On the grid of :meth:`substeps` the compiled path
        (:func:`~crane_adaptive.core.chain_kernel.advance`) runs RK4 and stops where a substep
        h would exceed REFINE / omega, omega the fastest mode of the chain in its current
        state; the rest of the period then goes on at STABILITY / omega, and so on.
        """
        self._prepare()
        substeps = self.substeps(dt)
        disturbance = self.disturbance
        drive = self.drive
        drive.command(force)
        held = drive.held
        wind = self.wind.force
        y = self._y.copy()
        t = self.time
        w = self.filtered_disturbance
        begun = 0.0  # where the grid starts within the period [s]
        chain_kernel = compiled_path()
        while True:
            h = (dt - begun) / substeps if begun else dt / substeps
            half = 0.5 * h
            pushes = np.empty(2 * substeps + 1)
            pushes[0] = disturbance(t)
            now = t
            for index in range(1, 2 * substeps, 2):
                pushes[index] = disturbance(now + half)
                pushes[index + 1] = disturbance(now + h)
                now += h
            done, w, omega = chain_kernel.advance(
                y, w, h, substeps, begun, held, pushes, wind, self.filter_gain, REFINE,
                *self._kernel)
            if done < 0:
                # a rope that blows up is reported, once, as a divergence
                if done == chain_kernel.NOT_FINITE or not np.all(np.isfinite(y)):
                    raise OverflowError('the structured plant left the finite numbers')
                raise ValueError('the mass matrix is not positive definite')
            for _ in range(done):
                t += h
            if done == substeps:
                break
            self.refinements += 1
            begun += done * h
            substeps = max(1, math.ceil((dt - begun) * omega / STABILITY - 1e-9))
        self._y = y
        self.time = t
        self.filtered_disturbance = w
        self.applied_force = drive.impulse(dt) / dt
        drive.finish(dt)
        self.wind.advance(dt)
        return self.state

    def substeps(self, dt: float) -> int:
        """
        Return the RK4 substeps of a period ``dt`` before any refinement: ceil(dt / h_max).

        h_max is the smaller of ``max_step`` and STABILITY / omega_max, omega_max the fastest
        mode of the chain at rest.
        """
        largest = self.max_step
        if self.fastest_mode > 0.0:
            largest = min(largest, STABILITY / self.fastest_mode)
        return max(1, math.ceil(dt / largest - 1e-9))

    def retune(self, crane: CraneParameters, plant: PlantParameters) -> None:
        """
        Take a new crane and plant structure from the next step, from the current state.

        The drive keeps its force, the wind its gust unless a wind parameter changed (then it
        restarts from plant.wind_seed). If the links changed (their number or lengths), every
        new link starts at the first link's angle and rate (a rigid sway, as at t0).
        """
        old_lengths = self.chain.lengths
        if _wind_key(plant) != _wind_key(self.parameters):
            self.wind = wind_from(plant)
        self.drive.time_constant = plant.drive_time_constant
        self.drive.rate_limit = plant.drive_rate_limit
        self.crane = crane
        self.parameters = plant
        self._prepare()
        if self.chain.lengths != old_lengths:
            y, links = self._y, len(old_lengths)
            self._y = self._state_vector(float(y[0]), float(y[links + 1]), float(y[1]),
                                         float(y[links + 2]))

    # -- what is observed ------------------------------------------------------------------
    @property
    def state(self) -> State:
        """(q1, q1', phi_1, phi_1'): the trolley and the rope's angle at the trolley."""
        y, links = self._y, self.chain.links
        return (float(y[0]), float(y[links + 1]), float(y[1]), float(y[links + 2]))

    @property
    def sensed_state(self) -> State:
        """
        Return what the sensors see (plant.swing_sensor): q1, q1' and the swing and its rate.

        rope_top: :attr:`state`. payload_chord: the line from the trolley to the payload, at
        (a, b) = sum_i l_i (sin phi_i, cos phi_i) below it; its angle atan2(a, b) and rate
        (a' b - a b') / (a^2 + b^2), a' = sum_i l_i cos phi_i phi_i', b' = -sum_i l_i sin
        phi_i phi_i' (D22).
        """
        if self.parameters.swing_sensor == 'rope_top':
            return self.state
        y, links = self._y, self.chain.links
        rates = y[links + 2:]
        across, down = self._chord()
        across_rate = float(np.dot(self._lengths * np.cos(self.angles), rates))
        down_rate = -float(np.dot(self._lengths * np.sin(self.angles), rates))
        rate = (across_rate * down - across * down_rate) / (across * across + down * down)
        return (float(y[0]), float(y[links + 1]), math.atan2(across, down), rate)

    def _chord(self) -> tuple:
        """Return the payload's place below the trolley: (horizontal, down) [m]."""
        lengths = self._lengths
        return (float(np.dot(lengths, np.sin(self.angles))),
                float(np.dot(lengths, np.cos(self.angles))))

    @property
    def payload_angle(self) -> float:
        """Return the angle from the vertical of the line from trolley to payload [rad]."""
        return math.atan2(*self._chord())

    @property
    def drive_force(self) -> float:
        """Return the drive's force on the trolley now [N]."""
        return self.drive.force

    def energy(self) -> float:
        """
        T + V [J], V = 0 with every link hanging: gravity and the rope's bending stiffness.

        V_b = k_b/2 phi^T L phi (D22, rope bending); friction and the bending damping have no
        potential (:meth:`bending_dissipation` is the power the damping takes).
        """
        velocities = np.concatenate(([self.velocity], self.rates))
        kinetic = 0.5 * float(velocities @ self.mass_matrix(self.angles) @ velocities)
        angles = self.angles
        potential = self._gravity * float(np.dot(self._moments, 1.0 - np.cos(angles)))
        if self._bends:
            potential += 0.5 * float(angles @ self._bending_stiffness @ angles)
        return kinetic + potential

    def bending_dissipation(self) -> float:
        """Return the power the rope's bending damping takes now, c_b phi'^T L phi' [W] (D22)."""
        rates = self.rates
        return float(rates @ self._bending_damping @ rates)

    def momentum(self) -> float:
        """Return the horizontal momentum of the whole crane [kg m/s] (dp/dt = the forces)."""
        velocities = np.concatenate(([self.velocity], self.rates))
        return float(self.mass_matrix(self.angles)[0] @ velocities)
