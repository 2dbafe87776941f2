"""
The structured plant's hot path, compiled by numba: RK4 substeps of the chain (D22).

:class:`~crane_adaptive.core.rigging.StructuredPlant` keeps the model (its arrays, the drive,
the wind, the disturbance) and its numpy right-hand side (``accelerations``, the reference this
path is tested against, test/test_plant_structure.py); :func:`advance` runs a uniform grid of
RK4 substeps of a control period on the state vector y = [q1, phi_1..phi_n, q1', phi_1'..phi_n']
with the forces at the stage times given, the same arithmetic as the reference but with scalar
loops: the mass matrix M(phi), its Cholesky factor and the solves, the Karnopp friction, the
stick event, the rope's bending torques at its ``joints`` (none: the unbent plant's arithmetic).
Before each substep it estimates the chain's fastest mode in the current state
(:func:`_fastest_mode`, from the links' tensions and the bending) and stops where the substep h
would exceed ``limit`` / omega, so that the caller can go on at a finer step
(docs/derivation.md, D22).

Compiled on first use and cached (``cache=True``: in __pycache__ beside this file, or numba's
cache directory when that is not writable).
"""

import math

from numba import njit
import numpy as np

NOT_POSITIVE_DEFINITE = -1  # advance's return when a mass matrix is not positive definite
NOT_FINITE = -2  # advance's return when the state left the finite numbers


@njit(cache=True)
def drive_force(tau, start, command, sign, rate_limit, ramp_time, gap, time_constant):
    """
    Return the drive's force tau seconds after ``command`` (:class:`~.rigging.Drive`).

    A ramp from ``start`` at ``sign`` ``rate_limit`` until ``ramp_time``, then the exponential
    ``command`` - ``sign`` ``gap`` e^{-(tau - ramp_time) / time_constant} (without a lag: the
    command; without lag and rate limit: the command from the start).
    """
    if time_constant == 0.0 and rate_limit == 0.0:
        return command
    if tau < ramp_time:
        return start + sign * rate_limit * tau
    if time_constant == 0.0:
        return command
    return command - sign * gap * math.exp(-(tau - ramp_time) / time_constant)


@njit(cache=True)
def _factor(matrix, size):
    """Overwrite the lower triangle of ``matrix`` with its Cholesky factor; False if not SPD."""
    for j in range(size):
        total = matrix[j, j]
        for k in range(j):
            total -= matrix[j, k] * matrix[j, k]
        if not total > 0.0:
            return False
        pivot = math.sqrt(total)
        matrix[j, j] = pivot
        for i in range(j + 1, size):
            value = matrix[i, j]
            for k in range(j):
                value -= matrix[i, k] * matrix[j, k]
            matrix[i, j] = value / pivot
    return True


@njit(cache=True)
def _solve(factor, vector, size):
    """Solve L L^T x = vector in place, L the lower triangle of ``factor``."""
    for i in range(size):
        value = vector[i]
        for k in range(i):
            value -= factor[i, k] * vector[k]
        vector[i] = value / factor[i, i]
    for i in range(size - 1, -1, -1):
        value = vector[i]
        for k in range(i + 1, size):
            value -= factor[k, i] * vector[k]
        vector[i] = value / factor[i, i]


@njit(cache=True)
def _system(y, push, wind, links, lengths, moments, inertia, total_mass, gravity, joints,
            joint_damping, joint_stiffness, sine, cosine, matrix, right):
    """
    Fill M(phi) (lower triangle) and Q - c - G of the state y, as StructuredPlant does.

    The first ``joints`` joints (between links i and i + 1) bend: the torque
    c_i (phi_{i+1}' - phi_i') + k_i (phi_{i+1} - phi_i) turns link i forwards and link i + 1
    back, -L_c phi' - L_k phi (D22, rope bending; c_i, k_i the arrays ``joint_damping``,
    ``joint_stiffness``: the rope's c_b, k_b, and the hook's c_h at the joint to the rigging).
    """
    for j in range(links):
        sine[j] = math.sin(y[1 + j])
        cosine[j] = math.cos(y[1 + j])
    rates = links + 2
    matrix[0, 0] = total_mass
    centrifugal = 0.0
    for j in range(links):
        matrix[j + 1, 0] = moments[j] * cosine[j]
        squared = y[rates + j] * y[rates + j]
        centrifugal += moments[j] * sine[j] * squared
        coriolis = 0.0
        for k in range(links):
            if k <= j:
                matrix[j + 1, k + 1] = inertia[j, k] * (cosine[j] * cosine[k]
                                                        + sine[j] * sine[k])
            coriolis += inertia[j, k] * (sine[j] * cosine[k] - cosine[j] * sine[k]) \
                * y[rates + k] * y[rates + k]
        right[j + 1] = -coriolis - gravity * moments[j] * sine[j] \
            + wind * lengths[j] * cosine[j]
    right[0] = push + wind + centrifugal
    for joint in range(joints):
        torque = joint_damping[joint] * (y[rates + joint + 1] - y[rates + joint]) \
            + joint_stiffness[joint] * (y[joint + 2] - y[joint + 1])
        right[joint + 1] += torque
        right[joint + 2] -= torque


@njit(cache=True)
def _solved(y, push, wind, links, lengths, moments, inertia, total_mass, gravity, bending,
            sine, cosine, matrix, right, unit, with_unit):
    """
    Solve M a = Q - c - G into ``right`` (and M b = e_0 into ``unit``); False if not SPD.

    ``bending`` is (joints, joint_damping, joint_stiffness) of :func:`_system`.
    """
    size = links + 1
    joints, joint_damping, joint_stiffness = bending
    _system(y, push, wind, links, lengths, moments, inertia, total_mass, gravity, joints,
            joint_damping, joint_stiffness, sine, cosine, matrix, right)
    if not _factor(matrix, size):
        return False
    _solve(matrix, right, size)
    if with_unit:
        for i in range(size):
            unit[i] = 0.0
        unit[0] = 1.0
        _solve(matrix, unit, size)
    return True


@njit(cache=True)
def _derivative(y, push, wind, links, lengths, moments, inertia, total_mass, gravity,
                friction, viscous, coulomb, static, stick_velocity, bending, sine, cosine,
                matrix, right, unit, out):
    """Write y' into ``out`` (Karnopp friction on the trolley); False if M is not SPD."""
    size = links + 1
    if not _solved(y, push, wind, links, lengths, moments, inertia, total_mass, gravity,
                   bending, sine, cosine, matrix, right, unit, friction):
        return False
    force = 0.0
    if friction:
        velocity = y[size]
        if abs(velocity) < stick_velocity:
            holding = -right[0] / unit[0]
            force = max(-static, min(static, holding))
        else:
            force = -math.copysign(coulomb, velocity) - viscous * velocity
    for i in range(size):
        out[i] = y[size + i]
        out[size + i] = right[i] + force * unit[i] if friction else right[i]
    return True


@njit(cache=True)
def _holds(y, push, wind, links, lengths, moments, inertia, total_mass, gravity, static,
           bending, sine, cosine, matrix, right, unit):
    """Tell whether static friction can hold the trolley still here (as StructuredPlant)."""
    if not _solved(y, push, wind, links, lengths, moments, inertia, total_mass, gravity,
                   bending, sine, cosine, matrix, right, unit, True):
        return False
    return abs(right[0] / unit[0]) <= static


@njit(cache=True)
def _bending_weight(node, joints, lengths, coefficients):
    """
    Return the Gershgorin row sum of D^T diag(coefficients) D at ``node`` (-1: the trolley).

    D maps the nodes' sideways displacements to the bending phi_{i+1} - phi_i of the rope's
    ``joints``: joint i reads nodes i - 1, i, i + 1 with 1/l_i, -(1/l_i + 1/l_{i+1}),
    1/l_{i+1}, row sum s_i = 2 (1/l_i + 1/l_{i+1}); node j's row of D^T D sums to at most
    sum_i |D_ij| s_i c_i over the joints that read it, c_i the joint's coefficient.
    """
    weight = 0.0
    for joint in range(max(node - 1, 0), min(node + 2, joints)):
        above, below = 1.0 / lengths[joint], 1.0 / lengths[joint + 1]
        if joint == node + 1:
            coefficient = above
        elif joint == node:
            coefficient = above + below
        else:
            coefficient = below
        weight += coefficients[joint] * coefficient * 2.0 * (above + below)
    return weight


@njit(cache=True)
def _fastest_mode(y, derivative, wind, links, lengths, masses, gravity, trolley_rate, sine,
                  cosine, trolley_mass, bending):
    """
    Estimate omega_max [rad/s] of the chain in the state y, its accelerations in derivative.

    The tension of link j is T_j = -u_j . sum_{i >= j} (m_i a_i - F_i), u_j its unit vector
    downwards, a_i the node's acceleration, F_i gravity and the wind on the payload; node j is
    a bead on a string under |T_j| above and |T_{j+1}| below, so omega^2 <= max_j
    2 (|T_j| / l_j + |T_{j+1}| / l_{j+1}) / m_j (Gershgorin). ``trolley_rate`` (viscous / the
    trolley's mass) bounds the trolley's own rate. The bending (``bending`` = (joints, the
    joints' damping and stiffness)) adds w_j(k) / m_j to node j's omega^2 and a damping rate
    w_j(c) / m_j, w_j :func:`_bending_weight` with the joints' coefficients: a mode of the
    system M x'' + C x' + K x = 0 has |lambda| <= max(sqrt(k), c), k and c the largest of
    M^-1 K and M^-1 C (D22, rope bending).
    """
    size = links + 1
    rates = links + 2
    trolley = derivative[size]
    node_x = trolley
    node_y = 0.0
    for j in range(links):
        acceleration = derivative[rates + j]
        rate = y[rates + j]
        node_x += lengths[j] * (acceleration * cosine[j] - rate * rate * sine[j])
        node_y += lengths[j] * (acceleration * sine[j] + rate * rate * cosine[j])
        sine[j] = masses[j] * node_x  # reused: m_i a_x,i, then the suffix sums
        cosine[j] = masses[j] * (node_y + gravity)
    sine[links - 1] -= wind
    largest = trolley_rate * trolley_rate
    joints, joint_damping, joint_stiffness = bending
    if joints > 0:
        largest = max(largest,
                      _bending_weight(-1, joints, lengths, joint_stiffness) / trolley_mass,
                      (_bending_weight(-1, joints, lengths, joint_damping) / trolley_mass) ** 2)
    below = 0.0  # |T_{j+1}| / l_{j+1}
    sum_x = 0.0
    sum_y = 0.0
    for j in range(links - 1, -1, -1):
        sum_x += sine[j]
        sum_y += cosine[j]
        angle = y[1 + j]
        tension = abs(-math.sin(angle) * sum_x + math.cos(angle) * sum_y) / lengths[j]
        square = 2.0 * (tension + below) / masses[j]
        if joints > 0:
            square += _bending_weight(j, joints, lengths, joint_stiffness) / masses[j]
            largest = max(largest,
                          (_bending_weight(j, joints, lengths, joint_damping) / masses[j]) ** 2)
        if square > largest:
            largest = square
        below = tension
    return math.sqrt(largest)


@njit(cache=True)
def _stage(y, slope, scale, stage, push, wind, lengths, moments, inertia, total_mass, gravity,
           friction, viscous, coulomb, static, stick_velocity, bending, sine, cosine, matrix,
           right, unit, out):
    """Write y' at y + scale slope (an RK4 stage) into ``out``; False if M is not SPD."""
    for i in range(y.shape[0]):
        stage[i] = y[i] + scale * slope[i]
    return _derivative(stage, push, wind, lengths.shape[0], lengths, moments, inertia,
                       total_mass, gravity, friction, viscous, coulomb, static, stick_velocity,
                       bending, sine, cosine, matrix, right, unit, out)


@njit(cache=True)
def advance(y, w, h, substeps, begun, drive, disturbance, wind, filter_gain, limit, lengths,
            moments, inertia, masses, total_mass, gravity, friction, viscous, coulomb, static,
            stick_velocity, trolley_rate, trolley_mass, joints, joint_damping, joint_stiffness):
    """
    Take up to ``substeps`` RK4 substeps of h from y (in place) and w; return (done, w, omega).

    The grid starts ``begun`` seconds into the drive's period; ``drive`` is its state
    (:func:`drive_force`'s arguments after tau), ``disturbance`` tau_d at the substep
    boundaries and middles (2 substeps + 1 values). Before each substep omega is the chain's
    fastest mode (:func:`_fastest_mode`); where h omega > ``limit`` it stops there
    (done < substeps). done is NOT_FINITE if the state left the finite numbers,
    NOT_POSITIVE_DEFINITE if a mass matrix is not positive definite (a state already beyond).
    The chain bends at its first ``joints`` joints (:func:`_system`; per-joint arrays).
    """
    start, command, sign, rate_limit, ramp_time, gap, time_constant = drive
    bending = (joints, joint_damping, joint_stiffness)
    links = lengths.shape[0]
    size = links + 1
    count = 2 * size
    sine = np.empty(links)
    cosine = np.empty(links)
    matrix = np.empty((size, size))
    right = np.empty(size)
    unit = np.zeros(size)
    k1 = np.empty(count)
    k2 = np.empty(count)
    k3 = np.empty(count)
    k4 = np.empty(count)
    stage = np.empty(count)
    half = 0.5 * h
    sixth = h / 6.0
    omega = 0.0
    for index in range(substeps):
        start_push = disturbance[2 * index]
        mid_push = disturbance[2 * index + 1]
        end_push = disturbance[2 * index + 2]
        tau = begun + index * h
        start_drive = drive_force(tau, start, command, sign, rate_limit, ramp_time, gap,
                                  time_constant)
        mid_drive = drive_force(tau + half, start, command, sign, rate_limit, ramp_time, gap,
                                time_constant)
        end_drive = drive_force(tau + h, start, command, sign, rate_limit, ramp_time, gap,
                                time_constant)
        if not _derivative(y, start_drive + start_push, wind, links, lengths, moments, inertia,
                           total_mass, gravity, friction, viscous, coulomb, static,
                           stick_velocity, bending, sine, cosine, matrix, right, unit, k1):
            return NOT_POSITIVE_DEFINITE, w, omega
        omega = _fastest_mode(y, k1, wind, links, lengths, masses, gravity, trolley_rate, sine,
                              cosine, trolley_mass, bending)
        if h * omega > limit:
            return index, w, omega
        aw = filter_gain * (start_push - w)
        if not _stage(y, k1, half, stage, mid_drive + mid_push, wind, lengths, moments, inertia,
                      total_mass, gravity, friction, viscous, coulomb, static, stick_velocity,
                      bending, sine, cosine, matrix, right, unit, k2):
            return NOT_POSITIVE_DEFINITE, w, omega
        bw = filter_gain * (mid_push - w - half * aw)
        if not _stage(y, k2, half, stage, mid_drive + mid_push, wind, lengths, moments, inertia,
                      total_mass, gravity, friction, viscous, coulomb, static, stick_velocity,
                      bending, sine, cosine, matrix, right, unit, k3):
            return NOT_POSITIVE_DEFINITE, w, omega
        cw = filter_gain * (mid_push - w - half * bw)
        if not _stage(y, k3, h, stage, end_drive + end_push, wind, lengths, moments, inertia,
                      total_mass, gravity, friction, viscous, coulomb, static, stick_velocity,
                      bending, sine, cosine, matrix, right, unit, k4):
            return NOT_POSITIVE_DEFINITE, w, omega
        dw = filter_gain * (end_push - w - h * cw)
        for i in range(count):
            y[i] = y[i] + sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
        w += sixth * (aw + 2.0 * (bw + cw) + dw)
        if friction and abs(y[size]) < stick_velocity and _holds(
                y, end_drive + end_push, wind, links, lengths, moments, inertia, total_mass,
                gravity, static, bending, sine, cosine, matrix, right, unit):
            y[size] = 0.0  # it sticks (the stick event of Karnopp's model)
    for i in range(count):
        if not math.isfinite(y[i]):
            return NOT_FINITE, w, omega
    return substeps, w, omega


@njit(cache=True)
def rates(y, push, wind, lengths, moments, inertia, masses, total_mass, gravity, friction,
          viscous, coulomb, static, stick_velocity, trolley_rate, trolley_mass, joints,
          joint_damping, joint_stiffness):
    """Return (y', omega) in the state y: the right-hand side of :func:`advance`, and its mode."""
    bending = (joints, joint_damping, joint_stiffness)
    links = lengths.shape[0]
    size = links + 1
    sine = np.empty(links)
    cosine = np.empty(links)
    matrix = np.empty((size, size))
    right = np.empty(size)
    unit = np.zeros(size)
    out = np.full(2 * size, np.nan)
    if not _derivative(y, push, wind, links, lengths, moments, inertia, total_mass, gravity,
                       friction, viscous, coulomb, static, stick_velocity, bending, sine, cosine,
                       matrix, right, unit, out):
        return out, np.nan
    return out, _fastest_mode(y, out, wind, links, lengths, masses, gravity, trolley_rate, sine,
                              cosine, trolley_mass, bending)
