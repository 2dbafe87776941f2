"""
The plant beyond (2.1) (core/rigging.py, docs/derivation.md D22): the physics checks.

The paper's runs stay bit-identical with the plant section at its defaults; one link is (2.1);
energy and momentum are conserved; the double pendulum's normal modes are the closed form's;
the lumped chain tends to the hanging chain; the rope's bending stores the energy of its spring
and dissipates c_b phi'^T L phi'; the drive lags and is rate-limited; the trolley sticks and
slides; the wind is seeded, stationary and pushes the payload.
"""

from dataclasses import replace
import math
from pathlib import Path

from crane_adaptive.core import rigging
from crane_adaptive.core.config import (
    ConfigError, CraneConfig, CraneParameters, DisturbanceParameters, load_config,
    PlantParameters)
from crane_adaptive.core.model import CranePlant, Disturbance
from crane_adaptive.core.plant import NUMERICS, PHYSICS, PlantSimulator, SimulationDiverged
from crane_adaptive.core.rigging import (
    build_chain, is_paper_model, joint_coefficients, REFINE, STABILITY, StructuredPlant,
    weighted_laplacian, Wind)
from crane_adaptive.core.simulator import divergence_verdict, LOG_COLUMNS, simulate
import numpy as np
import pytest
from scipy.special import jn_zeros
import yaml

ROOT = Path(__file__).resolve().parents[1]
CRANE = CraneParameters()
G = CRANE.gravity
CALM = Disturbance(DisturbanceParameters(amplitude=0.0, offset=0.0))
HELD = 1.0e12  # a trolley mass that holds the trolley still [kg]
# main's theta_hat at 200 s on config/paper.yaml (before the plant section existed)
PAPER_THETA_HAT_200S = [3187.149248504807, 252.8087230786097]


def structured(plant: PlantParameters, crane: CraneParameters = CRANE,
               initial=(0.0, 0.0, 0.0, 0.0), disturbance=CALM, max_step=0.002):
    return StructuredPlant(crane, plant, disturbance, initial, max_step)


def swing_jacobian(plant: StructuredPlant) -> np.ndarray:
    """d(phi'')/d(phi) at rest, by central differences of the plant's own right-hand side."""
    links = plant.chain.links
    zero = np.zeros(links)
    jacobian = np.empty((links, links))
    step = 1e-7
    for column in range(links):
        up, down = zero.copy(), zero.copy()
        up[column], down[column] = step, -step
        jacobian[:, column] = (plant.accelerations(up, zero, 0.0, 0.0, 0.0)[1:]
                               - plant.accelerations(down, zero, 0.0, 0.0, 0.0)[1:]) / (2 * step)
    return jacobian


# -- the paper's crane is untouched ----------------------------------------------------------

def test_the_paper_run_is_bit_identical_with_the_plant_section_spelled_out(
        tmp_path, paper_run_200s):
    document = yaml.safe_load((ROOT / 'config' / 'paper.yaml').read_text())
    parameters = document['/**']['ros__parameters']
    parameters.pop('plant', None)
    without = tmp_path / 'without_plant.yaml'
    without.write_text(yaml.safe_dump(document))
    defaults = CraneConfig().to_parameters()
    parameters['plant'] = {name.partition('.')[2]: value for name, value in defaults.items()
                           if name.startswith('plant.')}
    parameters['plant']['cable_length'] = parameters['crane']['cable_length']  # the same rope
    spelled = tmp_path / 'spelled_out.yaml'
    spelled.write_text(yaml.safe_dump(document))
    runs = [simulate(load_config(path), duration=200.0, rate=100.0)
            for path in (without, spelled)]
    for run in runs:
        assert np.array_equal(run.log, paper_run_200s.log)
        assert np.array_equal(run.payload_swing, run['q2'])
    assert paper_run_200s.theta_hat[-1].tolist() == PAPER_THETA_HAT_200S
    assert isinstance(PlantSimulator(load_config(spelled), 100.0).plant, CranePlant)


def test_one_link_without_hook_friction_lag_or_wind_is_the_crane_2_1():
    disturbance = Disturbance(DisturbanceParameters())
    initial = (0.5, -0.2, 0.3, 0.1)
    reference = CranePlant(CRANE, disturbance, initial, 0.002)
    plant = structured(PlantParameters(), initial=initial, disturbance=disturbance)
    rng = np.random.default_rng(3)
    largest = 0.0
    for _ in range(3000):  # 30 s under random forces and the disturbance (4.34)
        force = float(rng.normal() * 3000.0)
        reference.step(force, 0.01)
        plant.step(force, 0.01)
        largest = max(largest, float(np.max(np.abs(np.subtract(reference.state, plant.state)))))
        assert plant.applied_force == pytest.approx(force, rel=1e-12)
    assert largest < 1e-9
    assert abs(max(abs(value) for value in reference.state[2:])) > 0.01  # it did swing
    assert plant.filtered_disturbance == pytest.approx(reference.filtered_disturbance,
                                                       rel=1e-12)
    assert plant.payload_angle == pytest.approx(plant.state[2], abs=1e-15)


# -- the chain -------------------------------------------------------------------------------

def test_the_rope_hook_and_rigging_are_lumped_into_links():
    crane = CraneParameters(trolley_mass=1000.0, payload_mass=500.0, cable_length=4.0)
    heavy = build_chain(crane, PlantParameters(cable_mass=40.0, cable_links=4, hook_mass=30.0,
                                               rigging_length=1.5))
    assert heavy.lengths == (1.0, 1.0, 1.0, 1.0, 1.5)
    assert heavy.masses == (10.0, 10.0, 10.0, 5.0 + 30.0, 500.0)
    assert heavy.trolley_mass == 1000.0 + 5.0  # the top half-segment
    lumped = build_chain(crane, PlantParameters(hook_mass=30.0, cable_length=6.0))
    assert (lumped.lengths, lumped.masses) == ((6.0,), (530.0,))
    # massless joints are straight: a massless rope of 5 links, rigging without a hook
    straight = build_chain(crane, PlantParameters(cable_links=5, rigging_length=1.5))
    assert (straight.lengths, straight.masses) == ((5.5,), (500.0,))
    assert is_paper_model(PlantParameters(cable_links=5, rigging_length=1.5, cable_length=2.0))
    assert not is_paper_model(PlantParameters(hook_mass=1.0))


def test_a_payload_step_changes_the_payload_node_only(paper_config):
    config = paper_config.with_parameters(
        plant={'hook_mass': 100.0, 'rigging_length': 0.5},
        faults={'payload_step_time': 0.05, 'payload_step_factor': 1.5})
    simulator = PlantSimulator(config, 100.0)
    assert simulator.plant.chain.masses == (100.0, 800.0)
    for _ in range(6):
        simulator.advance(0.0)
    assert simulator.plant.chain.masses == (100.0, 1200.0)


# -- energy, momentum and the normal modes --------------------------------------------------

@pytest.mark.parametrize('parameters', [
    {},
    {'hook_mass': 200.0, 'rigging_length': 2.0},
    {'cable_mass': 100.0, 'cable_links': 19, 'hook_mass': 50.0, 'cable_length': 5.0},
], ids=['single', 'double', '19 links'])
def test_energy_and_momentum_are_conserved_without_input_disturbance_or_friction(parameters):
    plant = structured(PlantParameters(**parameters), initial=(0.0, 0.5, 0.4, 0.0))
    energy, momentum = plant.energy(), plant.momentum()
    drift = 0.0
    for _ in range(2000):  # 20 s
        plant.step(0.0, 0.01)
        drift = max(drift, abs(plant.energy() - energy) / energy)
    assert drift < 1e-6
    assert plant.momentum() == pytest.approx(momentum, rel=1e-9)
    assert np.ptp(plant.angles) > 1e-3 or plant.chain.links == 1  # the links bent
    assert plant.refinements == 0  # a swinging chain keeps the grid of its rest state


def test_the_double_pendulum_swings_at_its_two_normal_mode_frequencies():
    upper, lower, length, rigging = 200.0, 800.0, 1.0, 0.5
    crane = CraneParameters(trolley_mass=HELD, payload_mass=lower, cable_length=length)
    total = upper + lower
    root = math.sqrt(total * (total * (length + rigging) ** 2 - 4 * upper * length * rigging))
    closed_form = [math.sqrt(G * (total * (length + rigging) + sign * root)
                             / (2 * upper * length * rigging)) for sign in (-1.0, 1.0)]
    # The textbook linearisation (pivot held) gives the mode shapes to start from.
    mass = np.array([[total * length ** 2, lower * length * rigging],
                     [lower * length * rigging, lower * rigging ** 2]])
    stiffness = np.diag([total * G * length, lower * G * rigging])
    squares, shapes = np.linalg.eig(np.linalg.solve(mass, stiffness))
    order = np.argsort(squares)
    np.testing.assert_allclose(np.sqrt(squares[order]), closed_form, rtol=1e-12)
    parameters = PlantParameters(hook_mass=upper, rigging_length=rigging)
    linearised = np.sort(np.sqrt(-np.linalg.eigvals(swing_jacobian(structured(
        parameters, crane)))))
    np.testing.assert_allclose(linearised, closed_form, rtol=1e-6)
    for mode, omega in zip(order, closed_form):
        plant = structured(parameters, crane)
        shape = shapes[:, mode] / np.max(np.abs(shapes[:, mode]))
        plant.angles = 1e-3 * shape
        times, angles = [], []
        period = 2 * math.pi / omega
        for _ in range(int(10 * period / 0.005)):
            plant.step(0.0, 0.005)
            times.append(plant.time)
            angles.append(plant.angles[0])
        angles = np.array(angles)
        times = np.array(times)
        sign_changes = np.nonzero(np.diff(np.sign(angles)))[0]
        crossings = times[sign_changes] - angles[sign_changes] * (
            times[sign_changes + 1] - times[sign_changes]) / (
            angles[sign_changes + 1] - angles[sign_changes])
        measured = math.pi * (len(crossings) - 1) / (crossings[-1] - crossings[0])
        assert measured == pytest.approx(omega, rel=1e-3)
        # in a normal mode the two links keep their ratio: the other mode is not excited
        assert np.max(np.abs(plant.angles / plant.angles[0] - shape / shape[0])) < 1e-2 \
            or abs(plant.angles[0]) < 2e-4


def test_a_uniform_heavy_chain_tends_to_the_hanging_chain_frequencies():
    length = 1.0
    exact = jn_zeros(0, 3) / 2.0 * math.sqrt(G / length)
    crane = CraneParameters(trolley_mass=HELD, payload_mass=1e-9, cable_length=length)
    errors = []
    for links in (5, 10, 19):
        plant = structured(PlantParameters(cable_mass=10.0, cable_links=links), crane)
        lowest = np.sort(np.sqrt(-np.linalg.eigvals(swing_jacobian(plant)).real))[:3]
        errors.append(np.abs(lowest - exact) / exact)
    errors = np.array(errors)
    assert np.all(np.diff(errors, axis=0) < 0.0)  # every mode converges with the links
    # at 19 links (HoistingToolbox's): 0.08 %, 1.1 % and 4.1 % for the first three modes
    assert np.all(errors[-1] < [0.002, 0.015, 0.05])
    assert errors[-1][0] < errors[0][0] / 10.0


# -- the step, the compiled path and the verdict on a divergence -----------------------------

# The heavy container crane of config/container_crane.yaml with a lighter rope (100 kg): stiff
CONTAINER = CraneParameters(trolley_mass=1.0e4, payload_mass=4.5e4, cable_length=12.0)
LIGHT_ROPE = PlantParameters(cable_length=10.0, cable_mass=100.0, cable_links=19,
                             hook_mass=7000.0, rigging_length=2.0)
WHIRL_SEED = 1


def whirled_chain() -> StructuredPlant:
    """Return the light rope whirled from hanging at 3 rad/s, its links disturbed by 1e-6 rad."""
    plant = structured(LIGHT_ROPE, CONTAINER, initial=(0.0, 0.0, 0.0, 3.0))
    plant.angles = plant.angles + 1e-6 * np.random.default_rng(WHIRL_SEED).standard_normal(
        plant.chain.links)
    return plant


def spectral_radius(plant: StructuredPlant) -> float:
    """Return max |lambda| of the Jacobian of y' (numpy's reference) in the plant's state."""
    y = np.concatenate(([plant.position], plant.angles, [plant.velocity], plant.rates))
    jacobian = np.empty((y.size, y.size))
    for column in range(y.size):
        step = 1e-7 * max(1.0, abs(y[column]))
        up, down = y.copy(), y.copy()
        up[column] += step
        down[column] -= step
        jacobian[:, column] = (plant.reference_rates(up, 0.0, 0.0)
                               - plant.reference_rates(down, 0.0, 0.0)) / (2 * step)
    return float(np.max(np.abs(np.linalg.eigvals(jacobian))))


def test_the_step_follows_the_stiffest_mode_of_a_whipping_chain(monkeypatch):
    """The rest state's grid blows up on the whirled chain; the refined one conserves energy."""
    plant = whirled_chain()
    rest_step = 0.01 / plant.substeps(0.01)
    _, omega = plant.compiled_rates()
    assert rest_step * plant.fastest_mode <= STABILITY  # the grid of the rest state ...
    assert rest_step * omega > 2.83  # ... is beyond RK4's stability in the whirl's tension
    radius = spectral_radius(plant)  # omega, from the tensions, bounds the Jacobian's modes
    assert radius <= omega < 1.02 * radius, (WHIRL_SEED, omega, radius)
    energy, momentum = plant.energy(), plant.momentum()
    drift = 0.0
    for _ in range(100):  # 1 s, through the rope's whipping
        plant.step(0.0, 0.01)
        drift = max(drift, abs(plant.energy() - energy) / energy)
    assert plant.refinements > 0
    assert drift < 1e-9, (WHIRL_SEED, drift)  # 3.2e-13 measured
    assert plant.momentum() == pytest.approx(momentum, rel=1e-9, abs=1e-6)
    assert np.ptp(plant.angles) > 1e-3  # it did whip
    monkeypatch.setattr(rigging, 'REFINE', math.inf)  # the rest state's grid only (as before)
    fixed = whirled_chain()
    with pytest.raises(OverflowError, match='left the finite numbers'):
        for _ in range(100):
            fixed.step(0.0, 0.01)
    assert REFINE < 2.83  # the refinement comes while RK4 is still stable


@pytest.mark.parametrize('parameters', [
    {'coulomb_friction': 300.0, 'static_friction': 400.0, 'viscous_friction': 50.0},
    {'hook_mass': 200.0, 'rigging_length': 2.0, 'coulomb_friction': 300.0, 'wind_mean': 80.0},
    {'cable_mass': 100.0, 'cable_links': 19, 'hook_mass': 50.0, 'cable_length': 5.0,
     'coulomb_friction': 500.0, 'static_friction': 700.0, 'wind_mean': -40.0},
    {'cable_mass': 100.0, 'cable_links': 19, 'hook_mass': 50.0, 'cable_length': 5.0,
     'rigging_length': 1.0, 'rope_joint_damping': 92.0, 'rope_joint_stiffness': 46.0,
     'hook_joint_damping': 2000.0,
     'coulomb_friction': 500.0, 'static_friction': 700.0, 'wind_mean': -40.0},
], ids=['single', 'double', '19 links', 'bending rope'])
def test_the_compiled_path_is_the_numpy_reference(parameters):
    """The compiled path's y' against numpy's, stuck and sliding, at random states."""
    seed = 5
    rng = np.random.default_rng(seed)
    plant = structured(PlantParameters(**parameters))
    links = plant.chain.links
    largest = 0.0
    for trial in range(60):
        plant.angles = rng.uniform(-1.5, 1.5, links)
        plant.rates = rng.normal(0.0, 2.0, links)
        plant.velocity = float(rng.choice([0.0, 0.5e-3, -0.3, 1.2]))  # stuck or sliding
        push = float(rng.normal(0.0, 3000.0))
        compiled, _ = plant.compiled_rates(push)
        y = np.concatenate(([plant.position], plant.angles, [plant.velocity], plant.rates))
        reference = plant.reference_rates(y, push, plant.wind.force)
        error = np.max(np.abs(compiled - reference)) / np.max(np.abs(reference))
        largest = max(largest, error)
        assert error < 1e-11, (seed, trial, error)
    print(f'largest relative difference {largest:.1e}')


@pytest.mark.parametrize('bending', [{}, {'rope_joint_damping': 92.0,
                                          'rope_joint_stiffness': 46.0,
                                          'rigging_length': 1.0, 'hook_joint_damping': 500.0}],
                         ids=['unbent', 'bending'])
def test_the_compiled_steps_follow_rk4_on_the_numpy_reference(bending):
    """Without friction, lag or wind: plant.step against RK4 on reference_rates, to 1e-10."""
    parameters = PlantParameters(cable_mass=100.0, cable_links=19, hook_mass=50.0,
                                 cable_length=5.0, **bending)
    plant = structured(parameters, initial=(0.0, 0.5, 0.4, 0.0), max_step=0.002)
    y = np.concatenate(([plant.position], plant.angles, [plant.velocity], plant.rates))
    h = 0.01 / plant.substeps(0.01)
    for period in range(200):  # 2 s under a force that changes every period
        force = 2000.0 * math.sin(0.05 * period)
        plant.step(force, 0.01)
        for _ in range(plant.substeps(0.01)):
            k1 = plant.reference_rates(y, force, 0.0)
            k2 = plant.reference_rates(y + 0.5 * h * k1, force, 0.0)
            k3 = plant.reference_rates(y + 0.5 * h * k2, force, 0.0)
            k4 = plant.reference_rates(y + h * k3, force, 0.0)
            y = y + h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)
    compiled = np.concatenate(([plant.position], plant.angles, [plant.velocity], plant.rates))
    np.testing.assert_allclose(compiled, y, rtol=0.0, atol=1e-10)


def test_a_coarse_step_that_blows_up_is_told_a_numerical_blow_up(paper_config):
    """(2.1) with a 2 mm rope at one RK4 step per 0.1 s sample (h omega = 7.6): numerics."""
    coarse = paper_config.with_parameters(
        crane={'cable_length': 0.002}, disturbance={'amplitude': 0.0, 'offset': 0.0},
        simulation={'plant_max_step': 0.1, 'initial_state': (0.0, 0.0, 0.1, 0.0)},
        safety={'max_effort': 1.0, 'runaway_periods': 0})
    with pytest.raises(SimulationDiverged) as caught:
        simulate(coarse, duration=30.0, rate=10.0)
    assert caught.value.verdict == NUMERICS
    assert 'numerical blow-up' in str(caught.value) and '0.025 s' in str(caught.value)
    with pytest.raises(SimulationDiverged) as plain:  # as the plant raised it
        simulate(coarse, duration=30.0, rate=10.0, verdict=False)
    assert plain.value.verdict == '' and 'numerical' not in str(plain.value)
    finer = simulate(coarse.with_parameters(simulation={'plant_max_step': 0.025}),
                     duration=30.0, rate=10.0)
    assert np.all(np.isfinite(finer.log)) and np.abs(finer['q2']).max() <= 0.1 + 1e-12


def test_a_closed_loop_that_is_lost_is_told_diverged_by_its_physics(paper_config):
    """A dead time of 1 s loses the crane (test_evaluate); so it does at a quarter of the step."""
    lost = paper_config.with_parameters(plant={'drive_time_constant': 0.01},  # structured
                                        faults={'input_delay': 1.0},
                                        safety={'runaway_periods': 0})
    with pytest.raises(SimulationDiverged) as caught:
        simulate(lost, duration=30.0)
    assert caught.value.verdict == PHYSICS
    assert 'diverged (physics)' in str(caught.value) and 'swung past' in str(caught.value)
    verdict, finer = divergence_verdict(lost, 30.0, 100.0)
    assert verdict == PHYSICS and 'swung past' in finer


# -- the drive -------------------------------------------------------------------------------

# -- the rope's bending ------------------------------------------------------------------------

BENT_ROPE = {'cable_mass': 100.0, 'cable_links': 19, 'hook_mass': 50.0, 'cable_length': 5.0,
             'rigging_length': 1.0}


def test_the_bending_acts_on_the_ropes_joints_only_and_not_on_a_rigid_sway():
    """-c_b L phi' - k_b L phi: zero for a rigid sway and at the hook's joint, rope links only."""
    damping, stiffness = 300.0, 700.0
    bent = structured(PlantParameters(**BENT_ROPE, rope_joint_damping=damping,
                                      rope_joint_stiffness=stiffness))
    unbent = structured(PlantParameters(**BENT_ROPE))
    links = bent.chain.links
    assert (links, bent.chain.rope_links) == (20, 19)
    rng = np.random.default_rng(11)
    # a rigid sway of the rope, the rigging at its own angle: nothing bends
    angles = np.full(links, 0.3)
    angles[-1] = -0.2
    rates = np.full(links, 0.7)
    rates[-1] = 1.5
    np.testing.assert_array_equal(bent.accelerations(angles, rates, 0.2, 100.0, 0.0),
                                  unbent.accelerations(angles, rates, 0.2, 100.0, 0.0))
    # bent anywhere: the generalised force is -(c_b phi' + k_b phi) through the joints' L
    angles, rates = rng.uniform(-0.5, 0.5, links), rng.normal(0.0, 1.0, links)
    change = bent.accelerations(angles, rates, 0.2, 100.0, 0.0) \
        - unbent.accelerations(angles, rates, 0.2, 100.0, 0.0)
    torque = bent.mass_matrix(angles) @ change
    joint = damping * np.diff(rates[:19]) + stiffness * np.diff(angles[:19])
    expected = np.zeros(links)
    expected[:18] += joint  # a joint turns the link above towards the one below, and back
    expected[1:19] -= joint
    assert abs(torque[0]) < 1e-9 * np.max(np.abs(joint))  # internal: no force on the trolley
    np.testing.assert_allclose(torque[1:], expected, rtol=1e-9, atol=1e-9 * np.max(
        np.abs(joint)))
    laplacian = weighted_laplacian(joint_coefficients(bent.chain, bent.parameters)[0])
    assert np.all(laplacian[-1] == 0.0) and np.all(laplacian[:, -1] == 0.0)  # the hook is free


def test_the_hook_joint_damps_the_riggings_rotation_relative_to_the_rope():
    """-c_h (phi_r' - phi_{r-1}') between the rope's last link and the rigging, nothing else."""
    hook = 2500.0
    damped = structured(PlantParameters(**BENT_ROPE, hook_joint_damping=hook))
    free = structured(PlantParameters(**BENT_ROPE))
    links = damped.chain.links
    rng = np.random.default_rng(12)
    angles, rates = rng.uniform(-0.5, 0.5, links), rng.normal(0.0, 1.0, links)
    change = damped.accelerations(angles, rates, 0.2, 100.0, 0.0) \
        - free.accelerations(angles, rates, 0.2, 100.0, 0.0)
    torque = damped.mass_matrix(angles) @ change
    joint = hook * (rates[-1] - rates[-2])
    expected = np.zeros(links)
    expected[-2], expected[-1] = joint, -joint
    assert abs(torque[0]) < 1e-9 * abs(joint)
    np.testing.assert_allclose(torque[1:], expected, rtol=1e-9, atol=1e-9 * abs(joint))
    rates[-1] = rates[-2]  # the rigging turning with the rope's last link: no torque
    np.testing.assert_array_equal(damped.accelerations(angles, rates, 0.2, 100.0, 0.0),
                                  free.accelerations(angles, rates, 0.2, 100.0, 0.0))
    assert damped.bending_dissipation() == 0.0  # at rest
    damped.rates = rng.normal(0.0, 1.0, links)
    assert damped.bending_dissipation() == pytest.approx(
        hook * (damped.rates[-1] - damped.rates[-2]) ** 2, rel=1e-12)


def test_a_rope_without_mass_has_no_joints_to_bend():
    """A massless rope is one straight link: the bending parameters leave (2.1) as it is."""
    plant = PlantParameters(rope_joint_damping=92.0, rope_joint_stiffness=46.0, cable_links=19)
    assert is_paper_model(plant)
    hooked = replace(plant, hook_mass=200.0, rigging_length=2.0)
    chain = build_chain(CRANE, hooked)
    assert chain.links == 2 and not np.any(joint_coefficients(chain, hooked))


def test_the_bending_parameters_at_zero_are_the_unbent_plant_bit_for_bit():
    """Spelled out as 0 or left out: the same numbers, on the grid and in the compiled path."""
    parameters = dict(BENT_ROPE, coulomb_friction=300.0, viscous_friction=50.0,
                      drive_time_constant=0.1, wind_gust_std=100.0)
    plants = [structured(PlantParameters(**parameters, **zeros), initial=(0.0, 0.5, 0.3, 0.0),
                         disturbance=Disturbance(DisturbanceParameters()))
              for zeros in ({}, {'rope_joint_damping': 0.0, 'rope_joint_stiffness': 0.0})]
    for period in range(200):
        force = 3000.0 * math.sin(0.1 * period)
        states = [np.concatenate(([plant.step(force, 0.01)[0]], plant.angles, plant.rates))
                  for plant in plants]
        assert np.array_equal(*states), period
    assert plants[0].fastest_mode == plants[1].fastest_mode
    damped = structured(PlantParameters(**parameters, rope_joint_damping=1.0),
                        initial=(0.0, 0.5, 0.3, 0.0))
    assert not np.array_equal(damped.compiled_rates(10.0)[0], plants[0].compiled_rates(10.0)[0])


def test_the_bending_stiffness_stores_energy_and_keeps_momentum():
    """Stiffness only, no input or friction: T + V + k_b/2 phi^T L phi is conserved."""
    stiffness = 1000.0
    plant = structured(PlantParameters(**BENT_ROPE, rope_joint_stiffness=stiffness),
                       initial=(0.0, 0.5, 0.4, 0.0))
    spring_matrix = weighted_laplacian(joint_coefficients(plant.chain, plant.parameters)[1])
    energy, momentum = plant.energy(), plant.momentum()
    drift = spring = 0.0
    for _ in range(1000):  # 10 s
        plant.step(0.0, 0.01)
        drift = max(drift, abs(plant.energy() - energy) / energy)
        spring = max(spring, 0.5 * float(plant.angles @ spring_matrix @ plant.angles))
    assert drift < 1e-7  # 7.2e-9 measured
    assert spring > 100.0 * 1e-7 * energy  # without the spring's potential it would fail
    assert plant.momentum() == pytest.approx(momentum, rel=1e-9)
    assert plant.refinements == 0


@pytest.mark.parametrize('hook', [0.0, 300.0], ids=['rope', 'rope and hook'])
def test_the_bending_damping_dissipates_its_rayleigh_power(hook):
    """E never increases, and E(0) - E(t) is the integral of phi'^T L_c phi'."""
    plant = structured(PlantParameters(**BENT_ROPE, rope_joint_damping=50.0,
                                       rope_joint_stiffness=1000.0, hook_joint_damping=hook),
                       initial=(0.0, 0.5, 0.4, 0.0))
    period = 0.01
    energies, powers = [plant.energy()], [plant.bending_dissipation()]
    for _ in range(1000):  # 10 s
        plant.step(0.0, period)
        energies.append(plant.energy())
        powers.append(plant.bending_dissipation())
    energies, powers = np.array(energies), np.array(powers)
    start = energies[0]
    assert np.all(np.diff(energies) < 1e-10 * start)  # the integrator's noise at most
    dissipated = np.concatenate(([0.0], np.cumsum(0.5 * (powers[1:] + powers[:-1]) * period)))
    lost = start - energies
    assert lost[-1] > 1e-5 * start  # the damping did take energy (1.7e-4 measured)
    # by the trapezoid rule on the period's grid: within 2e-4 of what was lost (measured)
    assert np.max(np.abs(lost - dissipated)) < 1e-3 * lost[-1]
    assert np.all(powers >= 0.0)


def test_the_fastest_mode_counts_the_bending_damping():
    """Heavy damping is a fast real mode: the rest grid and the state's estimate include it."""
    damped = replace(LIGHT_ROPE, cable_mass=200.0, rope_joint_damping=2000.0,
                     rope_joint_stiffness=46.0)
    rest = structured(damped, CONTAINER)
    assert rest.fastest_mode == pytest.approx(spectral_radius(rest), rel=1e-6)
    undamped = structured(replace(damped, rope_joint_damping=0.0), CONTAINER)
    assert rest.fastest_mode > 10.0 * undamped.fastest_mode  # 10800 against 606 rad/s
    plant = structured(damped, CONTAINER, initial=(0.0, 0.0, 0.1, 0.0))
    _, omega = plant.compiled_rates()
    radius = spectral_radius(plant)
    assert radius <= omega < 1.05 * radius  # a bound, and not one that refines every step
    energy = plant.energy()
    for _ in range(20):
        plant.step(0.0, 0.05)
        assert plant.energy() <= energy * (1.0 + 1e-12)
        energy = plant.energy()
    assert plant.refinements == 0 and np.all(np.isfinite(plant.angles))


def test_the_lagging_drive_follows_the_step_response_and_the_crane_feels_it():
    lag, command, period = 0.4, 1000.0, 0.01
    plant = structured(PlantParameters(drive_time_constant=lag))
    impulse = 0.0
    for step in range(1, 201):
        plant.step(command, period)
        t = step * period
        assert plant.drive_force == pytest.approx(command * (1 - math.exp(-t / lag)), rel=1e-9)
        mean = command * (1 - lag * (math.exp(-(t - period) / lag) - math.exp(-t / lag))
                          / period)
        assert plant.applied_force == pytest.approx(mean, rel=1e-9)
        impulse += plant.applied_force * period
    # dp/dt = F: the crane's momentum is the drive's impulse, u (t - T (1 - e^{-t/T}))
    expected = command * (2.0 - lag * (1 - math.exp(-2.0 / lag)))
    assert plant.momentum() == pytest.approx(expected, rel=1e-9)
    assert impulse == pytest.approx(expected, rel=1e-9)


def test_the_rate_limited_drive_ramps_and_never_exceeds_its_rate():
    rate, period = 2000.0, 0.01
    plant = structured(PlantParameters(drive_rate_limit=rate))
    forces = []
    for _ in range(100):
        plant.step(1000.0, period)
        forces.append(plant.drive_force)
    t = period * np.arange(1, 101)
    np.testing.assert_allclose(forces, np.minimum(rate * t, 1000.0), rtol=1e-12)
    assert plant.momentum() == pytest.approx(1000.0 * (1.0 - 0.25), rel=1e-9)  # ramp 0.5 s
    both = structured(PlantParameters(drive_rate_limit=rate, drive_time_constant=0.2))
    previous = 0.0
    for command in [3000.0] * 500 + [-3000.0] * 500:
        both.step(command, period)
        assert abs(both.drive_force - previous) <= rate * period * (1 + 1e-12)
        previous = both.drive_force
    assert both.drive_force == pytest.approx(-3000.0, abs=1.0)


def test_through_the_simulator_applied_force_is_the_drives_mean_force(paper_config):
    config = paper_config.with_parameters(plant={'drive_time_constant': 0.3},
                                          simulation={'duration': 5.0})
    result = simulate(config)
    applied, sent = result['applied_force'], result['force']
    assert list(result.log.shape) == [501, len(LOG_COLUMNS)]
    lag = 0.3
    # the drive's first-order lag of the held command, exactly discretised
    decay = math.exp(-0.01 / lag)
    force, expected = 0.0, []
    for command in sent:
        mean = command - (command - force) * lag * (1 - decay) / 0.01
        force = command - (command - force) * decay
        expected.append(mean)
    np.testing.assert_allclose(applied[:-1], expected[:-1], rtol=1e-9, atol=1e-9)
    assert np.max(np.abs(applied - sent)) > 10.0


# -- friction --------------------------------------------------------------------------------

def test_below_static_friction_the_trolley_stays_stuck_above_it_slides_on_the_kinetic_force():
    friction = PlantParameters(coulomb_friction=500.0, static_friction=800.0)
    stuck = structured(friction)
    for _ in range(500):
        stuck.step(790.0, 0.01)
    assert np.max(np.abs(stuck.state)) < 1e-12
    sliding = structured(friction)
    momenta, velocities = [], []
    for _ in range(500):
        sliding.step(810.0, 0.01)
        momenta.append(sliding.momentum())
        velocities.append(sliding.velocity)
    # it breaks away: 10 N above the static friction take it out of the band in 0.47 s
    (outside,) = np.nonzero(np.array(velocities) > friction.stick_velocity)
    broke_away = outside[0] + 1
    assert 40 < broke_away < 60 and len(outside) == len(velocities) - outside[0]
    # then dp/dt = force - coulomb_friction (the payload's swing does not change it)
    rates = np.diff(momenta[broke_away:]) / 0.01
    np.testing.assert_allclose(rates, 810.0 - 500.0, rtol=1e-9)


def test_a_sliding_trolley_decelerates_on_coulomb_and_viscous_friction_and_stops():
    crane = CraneParameters(payload_mass=1.0)
    total = crane.trolley_mass + crane.payload_mass
    plant = structured(PlantParameters(coulomb_friction=500.0), crane,
                       initial=(0.0, 0.5, 0.0, 0.0))
    for _ in range(200):
        plant.step(0.0, 0.01)
    assert plant.momentum() == pytest.approx(total * 0.5 - 500.0 * 2.0, rel=1e-9)
    for _ in range(800):  # it stops at 4.66 s, 1.165 m on, and stays
        plant.step(0.0, 0.01)
    stopped_at = plant.position
    assert stopped_at == pytest.approx(total * 0.5 ** 2 / (2 * 500.0), rel=1e-3)
    assert abs(plant.velocity) < plant.parameters.stick_velocity
    viscous = structured(PlantParameters(viscous_friction=200.0), crane,
                         initial=(0.0, 0.5, 0.0, 0.0))
    for _ in range(1000):
        viscous.step(0.0, 0.01)
    # a trolley with a 1 kg hook swings it a little: e^{-c t / (M + m)} to the swing's share
    assert viscous.velocity == pytest.approx(0.5 * math.exp(-200.0 * 10.0 / total), rel=1e-3)


# -- wind ------------------------------------------------------------------------------------

def test_the_gusts_are_seeded_stationary_with_their_std_and_correlation_time():
    def series(seed, count):
        wind = Wind(0.0, 300.0, 2.0, seed)
        values = np.empty(count)
        for index in range(count):
            values[index] = wind.force
            wind.advance(0.01)
        return values

    first = series(5, 400_000)
    assert np.array_equal(first[:1000], series(5, 1000))
    assert not np.array_equal(first[:1000], series(6, 1000))
    assert first.std() == pytest.approx(300.0, rel=0.06)
    assert abs(first.mean()) < 30.0
    lag = 200  # samples: one correlation time
    correlation = np.corrcoef(first[:-lag], first[lag:])[0, 1]
    assert correlation == pytest.approx(math.exp(-1.0), abs=0.05)
    assert first[0] != 0.0  # drawn from the stationary law, not started at zero


def test_a_mean_wind_holds_the_payload_at_atan_f_over_m_g_and_acts_on_the_payload():
    force = 400.0
    crane = CraneParameters(trolley_mass=HELD)
    angle = math.atan(force / (crane.payload_mass * G))
    single = structured(PlantParameters(wind_mean=force), crane, initial=(0, 0, angle, 0))
    for _ in range(500):
        single.step(0.0, 0.01)
    assert single.payload_angle == pytest.approx(angle, abs=1e-9)
    # with a hook: each link leans by the wind over the weight below it
    hook, rigging = 200.0, 0.5
    parameters = PlantParameters(wind_mean=force, hook_mass=hook, rigging_length=rigging)
    lean = [math.atan(force / ((hook + crane.payload_mass) * G)),
            math.atan(force / (crane.payload_mass * G))]
    double = structured(parameters, crane)
    double.angles = np.array(lean)
    calm = structured(PlantParameters(hook_mass=hook, rigging_length=rigging), crane)
    calm.angles = np.array(lean)
    for _ in range(500):
        double.step(0.0, 0.01)
        calm.step(0.0, 0.01)
    np.testing.assert_allclose(double.angles, lean, atol=1e-9)
    assert np.max(np.abs(calm.angles - lean)) > 1e-2  # without the wind it swings back
    expected = math.atan2(math.sin(lean[0]) + rigging * math.sin(lean[1]),
                          math.cos(lean[0]) + rigging * math.cos(lean[1]))
    assert double.payload_angle == pytest.approx(expected, abs=1e-9)
    # on a free trolley the wind is an outside force: dp/dt = F
    free = structured(PlantParameters(wind_mean=force))
    for _ in range(100):
        free.step(0.0, 0.01)
    assert free.momentum() == pytest.approx(force * 1.0, rel=1e-9)
    assert free.angles[0] > 0.0  # the payload is blown ahead of the trolley


def test_the_gusts_are_reproducible_through_the_simulator(paper_config):
    config = paper_config.with_parameters(plant={'wind_gust_std': 200.0, 'wind_seed': 3})
    runs = [PlantSimulator(config, 100.0) for _ in range(3)]
    runs[2] = PlantSimulator(config.with_parameters(plant={'wind_seed': 4}), 100.0)
    for _ in range(300):
        for run in runs:
            run.advance(100.0)
    assert runs[0].state == runs[1].state
    assert runs[0].state != runs[2].state


# -- the simulator and the sensor -----------------------------------------------------------

def test_the_sensor_measures_the_ropes_angle_and_the_log_the_payloads_swing(paper_config):
    config = paper_config.with_parameters(plant={'hook_mass': 100.0, 'rigging_length': 1.0},
                                          simulation={'initial_state': [0.0, 0.0, 0.2, 0.0]})
    simulator = PlantSimulator(config, 100.0)
    for _ in range(150):
        simulator.advance(500.0)
    plant = simulator.plant
    assert simulator.measurement() == simulator.state == plant.state
    assert simulator.state[2] == plant.angles[0] != plant.angles[1]
    assert simulator.payload_angle == plant.payload_angle
    result = simulate(config, duration=20.0)
    assert result.payload_swing.shape == (2001,)
    assert result.payload_swing[0] == pytest.approx(0.2, abs=1e-15)  # a rigid initial sway
    assert np.max(np.abs(result.payload_swing - result['q2'])) > 1e-3


def test_a_payload_chord_sensor_measures_the_payloads_line_and_its_rate(paper_config):
    config = paper_config.with_parameters(
        plant={'hook_mass': 300.0, 'rigging_length': 1.5, 'cable_mass': 40.0,
               'cable_links': 3, 'swing_sensor': 'payload_chord'},
        simulation={'initial_state': [0.0, 0.0, 0.2, 0.0]})
    simulator = PlantSimulator(config, 1000.0)
    angles, measured = [], []
    for _ in range(1500):
        simulator.advance(800.0)
        angles.append(simulator.payload_angle)
        measured.append(simulator.measurement())
    plant = simulator.plant
    q1, dq1, chord, chord_rate = measured[-1]
    assert (q1, dq1) == plant.state[:2]
    assert chord == simulator.payload_angle != plant.state[2]  # not the rope's top
    # the rate is the chord angle's derivative (central differences over the 1 ms samples)
    rates = np.array([sample[3] for sample in measured])
    derivative = np.gradient(np.array(angles), 1e-3)
    assert np.max(np.abs(rates[1:-1] - derivative[1:-1])) < 1e-3 * np.max(np.abs(rates))
    assert np.max(np.abs(rates)) > 0.05  # it swings


def test_retuning_keeps_the_state_and_switches_the_plant(paper_config):
    simulator = PlantSimulator(paper_config, 100.0)
    for _ in range(100):
        simulator.advance(1000.0)
    before = simulator.state
    simulator.retune(paper_config.with_parameters(plant={'hook_mass': 50.0,
                                                         'rigging_length': 0.5,
                                                         'drive_time_constant': 0.5}))
    assert isinstance(simulator.plant, StructuredPlant) and simulator.state == before
    assert list(simulator.plant.angles) == [before[2], before[2]]  # a rigid sway
    assert simulator.plant.drive_force == 1000.0  # the lagging drive goes on from 1000 N
    simulator.advance(0.0)
    assert simulator.applied_force > 900.0
    for _ in range(100):
        simulator.advance(1000.0)
    angles = simulator.plant.angles.copy()
    simulator.retune(paper_config.with_parameters(plant={'hook_mass': 50.0,
                                                         'rigging_length': 0.5,
                                                         'coulomb_friction': 100.0}))
    assert np.array_equal(simulator.plant.angles, angles)  # the same links: kept
    simulator.retune(paper_config)
    assert isinstance(simulator.plant, CranePlant) and simulator.state[2] == angles[0]


# -- configuration ---------------------------------------------------------------------------

@pytest.mark.parametrize('name, value, expected', [
    ('cable_mass', -1.0, r'plant\.cable_mass = -1\.0 is out of range: allowed \[0'),
    ('cable_links', 0, r'plant\.cable_links = 0 is out of range: allowed \[1, 100\]'),
    ('cable_links', 2.5, r'plant\.cable_links = 2\.5 must be an integer in \[1, 100\]$'),
    ('cable_links', 19.0, r'plant\.cable_links = 19\.0 must be an integer in \[1, 100\] '
                          r'\(write 19\)'),
    ('cable_links', True, r'plant\.cable_links = True must be an integer'),
    ('cable_links', 1000, r'plant\.cable_links = 1000 is out of range'),
    ('hook_mass', -5.0, r'plant\.hook_mass = -5\.0 is out of range'),
    ('rigging_length', -0.5, r'plant\.rigging_length = -0\.5 is out of range'),
    ('cable_length', -1.0, r'plant\.cable_length = -1\.0 is out of range'),
    ('drive_time_constant', -0.1, r'plant\.drive_time_constant = -0\.1 is out of range'),
    ('drive_rate_limit', -1.0, r'plant\.drive_rate_limit = -1\.0 is out of range'),
    ('viscous_friction', -1.0, r'plant\.viscous_friction = -1\.0 is out of range'),
    ('rope_joint_damping', -1.0, r'plant\.rope_joint_damping = -1\.0 is out of range'),
    ('rope_joint_stiffness', -1.0, r'plant\.rope_joint_stiffness = -1\.0 is out of range'),
    ('hook_joint_damping', -1.0, r'plant\.hook_joint_damping = -1\.0 is out of range'),
    ('swing_sensor', 'camera', r"plant\.swing_sensor = 'camera'"),
    ('coulomb_friction', -1.0, r'plant\.coulomb_friction = -1\.0 is out of range'),
    ('stick_velocity', 0.0, r'plant\.stick_velocity = 0\.0 is out of range: allowed \(0, 1\]'),
    ('wind_gust_std', -1.0, r'plant\.wind_gust_std = -1\.0 is out of range'),
    ('wind_gust_time_constant', 0.0, r'plant\.wind_gust_time_constant = 0\.0 is out of range'),
    ('wind_seed', -1, r'plant\.wind_seed = -1 is out of range'),
    ('wind_seed', 0.5, r'plant\.wind_seed = 0\.5 must be an integer'),
    ('hook_mass', 'heavy', r'plant\.hook_mass must be a number'),
])
def test_invalid_plant_values_are_refused_naming_the_field(name, value, expected):
    with pytest.raises(ConfigError, match=expected):
        CraneConfig.from_parameters({f'plant.{name}': value})


def test_static_friction_below_the_kinetic_is_refused():
    with pytest.raises(ConfigError, match=r'plant\.static_friction = 100\.0 must be 0'):
        PlantParameters(coulomb_friction=200.0, static_friction=100.0)
    assert PlantParameters(coulomb_friction=200.0).breakaway_friction == 200.0
    assert PlantParameters(cable_links=19).links == 19
    assert type(PlantParameters(cable_links=np.int64(19)).cable_links) is int


# -- the plant node ---------------------------------------------------------------------------

def test_the_plant_node_runs_the_structured_crane_like_the_library(ros_context):
    """Over DDS, in lockstep: the joint states follow PlantSimulator fed the same commands."""
    from crane_adaptive import topics
    from crane_adaptive.nodes.plant import PlantNode
    from node_helpers import NodeRig, overrides
    from rcl_interfaces.msg import ParameterType
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    structure = {'plant.hook_mass': 150.0, 'plant.rigging_length': 1.5,
                 'plant.drive_time_constant': 0.1, 'plant.coulomb_friction': 200.0,
                 'plant.wind_mean': 300.0, 'plant.wind_gust_std': 100.0, 'plant.wind_seed': 2}
    duration = 3.0

    def command(stamp: float) -> float:
        return 3000.0 * math.sin(2.0 * stamp) + 500.0

    received = []
    with NodeRig(ros_context) as rig:
        plant = rig.add(PlantNode(context=ros_context, parameter_overrides=overrides({
            'use_sim_time': True, 'lockstep': True, 'simulation.duration': duration,
            **structure})))
        driver = rig.add(Node('driver', context=ros_context))
        commands = driver.create_publisher(Float64MultiArray, topics.EFFORT_COMMANDS, 100)

        def reply(message: JointState) -> None:
            received.append(message)
            stamp = message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec
            commands.publish(Float64MultiArray(data=[command(stamp)]))
        driver.create_subscription(JointState, topics.JOINT_STATES, reply, 100)
        rig.spin_until(lambda: plant.finished, timeout=60.0, what='the run to finish')
        assert isinstance(plant.simulator.plant, StructuredPlant)
        # a run-time change is validated and applied, like crane.* and faults.*
        # an integer declared INTEGER: a double is refused by its type, as rclpy refuses it
        declared = plant.describe_parameter('plant.cable_links')
        assert declared.type == ParameterType.PARAMETER_INTEGER
        for wrong in (2.5, 19.0):
            (refused,) = plant.set_parameters([Parameter('plant.cable_links', value=wrong)])
            assert not refused.successful and 'INTEGER' in refused.reason
        (refused,) = plant.set_parameters([Parameter('plant.cable_links', value=101)])
        assert not refused.successful and 'out of range' in refused.reason
        (accepted,) = plant.set_parameters([Parameter('plant.cable_mass', value=60.0)])
        assert accepted.successful, accepted.reason
        assert plant.simulator.plant.parameters.cable_mass == 60.0
    config = CraneConfig.from_parameters({'simulation.duration': duration, **structure})
    library = PlantSimulator(config, config.simulation.rate)
    expected, payload = [], []
    for _ in range(int(round(duration * config.simulation.rate)) + 1):
        expected.append(library.measurement())
        payload.append(library.payload_angle)
        library.advance(command(library.time))
    assert len(received) == len(expected)
    published = np.array([[m.position[0], m.velocity[0], m.position[1], m.velocity[1]]
                          for m in received])
    np.testing.assert_allclose(published, np.array(expected), rtol=1e-12, atol=1e-12)
    # the structure was applied: the rope's angle is not the payload's, and (2.1) differs
    assert np.max(np.abs(np.array(payload) - published[:, 2])) > 1e-3
    paper = PlantSimulator(CraneConfig(), 100.0)
    for stamp in [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in received][:-1]:
        paper.advance(command(stamp))
    assert abs(paper.state[2] - published[-1, 2]) > 1e-3
