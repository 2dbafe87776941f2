"""crane-adaptive design: the margins computed, the paper's design, the margins simulated."""

from dataclasses import replace
import math

from crane_adaptive.cli.main import main
from crane_adaptive.core import baselines, industrial
from crane_adaptive.core.config import BaselineParameters, ConfigError, load_config
from crane_adaptive.core.controllers import make_loop
from crane_adaptive.core.design import (
    baseline_step, choose_pole, closed_loop_matrix, configure, crossing_margins, DataSheet,
    delay_periods, DesignError, LAW_STATES, law_step, loop_margins, LoopModel, plant_model,
    spectral_radius)
from crane_adaptive.core.loop import RUNAWAY
from crane_adaptive.core.model import Disturbance
from crane_adaptive.core.plant import SimulationDiverged
from crane_adaptive.core.rigging import StructuredPlant
from crane_adaptive.core.simulator import MODE_CODES, simulate
import numpy as np
import pytest


def test_margins_of_an_integrator_with_delay_are_the_analytical_ones():
    # L(s) = k e^{-s tau} / s: crossover k, PM = 90 deg - k tau, DM = pi / (2 k) - tau
    gain, delay = 2.0, 0.1
    omegas = np.geomspace(1e-2, 1e2, 20000)
    response = gain * np.exp(-1j * omegas * delay) / (1j * omegas)
    phase, crossover, margin = crossing_margins(omegas, response)
    assert crossover == pytest.approx(gain, rel=1e-3)
    assert phase == pytest.approx(90.0 - math.degrees(gain * delay), abs=0.05)
    assert margin == pytest.approx(math.pi / (2.0 * gain) - delay, rel=1e-3)


def test_margins_of_a_sampled_integrator_loop_are_the_analytical_ones():
    # x+ = x + h u, u = -(g / h) x one period late: z^2 - z + g = 0 is stable for g < 1,
    # so the gain margin is 1 / g; with one more period z^3 - z^2 + g: stable for g < 0.618
    g, h = 0.25, 0.1
    loop = LoopModel(np.eye(1), np.array([[h]]), np.eye(1), np.zeros((0, 0)),
                     np.zeros((0, 1)), np.zeros((1, 0)), np.array([[-g / h]]), 1, h)
    margins = loop_margins(loop)
    assert margins.stable
    assert margins.gain_up == pytest.approx(20.0 * math.log10(1.0 / g), abs=1e-3)
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    assert spectral_radius(closed_loop_matrix(loop, golden / g * 0.99, 1)) < 1.0
    assert spectral_radius(closed_loop_matrix(loop, golden / g * 1.01, 1)) > 1.0
    # the first extra delay that loses it, by eigenvalues, and the frequency-domain margin
    first = delay_periods(loop)
    assert spectral_radius(closed_loop_matrix(loop, 1.0, first - 1)) < 1.0
    assert (first - 1) * h <= margins.delay + h and margins.delay <= first * h + h


@pytest.mark.parametrize('kind', ['oracle', 'lqr', 'zvd', 'energy'])
@pytest.mark.parametrize('velocity_source', ['measured', 'filtered_derivative'])
def test_the_linearised_laws_are_the_code_near_rest(kind, velocity_source):
    # each law in the supervised loop, fed small random states, against its linearised step
    seed = 7
    rng = np.random.default_rng(seed)
    config = configure(DataSheet(delay=0.1, drive_time_constant=0.1), 1.2).with_parameters(
        safety={'velocity_source': velocity_source})
    loop = make_loop(config, kind)
    loop.on_reference(0.0)
    step = law_step(config, config.crane.theta, 0.01) if kind == 'oracle' \
        else baseline_step(config, kind, 0.01)
    state = np.zeros(LAW_STATES)
    scale = 1e-6
    for index in range(300):
        x = np.zeros(4) if index == 0 else scale * rng.standard_normal(4)
        sent = loop.on_measurement(index * 10_000_000, tuple(x))
        state, force = step(state, x)
        assert sent.force == pytest.approx(force, abs=1e-9 * config.crane.trolley_mass), \
            f'seed {seed}, sample {index}'


@pytest.mark.parametrize('bending', [(0.0, 0.0, 0.0), (300.0, 200.0, 0.0), (0.0, 0.0, 40.0)],
                         ids=['unbent', 'bending', 'hook joint'])
def test_the_linearised_plant_is_the_structured_plant_near_rest(bending):
    seed = 3
    rng = np.random.default_rng(seed)
    damping, stiffness, hook = bending
    sheet = DataSheet(hook_mass=200.0, rigging_length=0.5, rope_mass=50.0, rope_links=4,
                      drive_time_constant=0.1, rope_joint_damping=damping,
                      rope_joint_stiffness=stiffness, hook_joint_damping=hook)
    config = configure(sheet, 2.0)
    assert (config.plant.rope_joint_damping, config.plant.rope_joint_stiffness,
            config.plant.hook_joint_damping) == bending
    a, b, _ = plant_model(config)
    plant = StructuredPlant(config.crane, config.plant, Disturbance(config.disturbance),
                            (0.0, 0.0, 0.0, 0.0), 0.002)
    links = plant.chain.links
    y = 1e-6 * rng.standard_normal(a.shape[0])
    expected = plant.accelerations(y[1:links + 1], y[links + 2:2 * links + 2],
                                   float(y[links + 1]), float(y[-1]), 0.0)
    rows = slice(links + 1, 2 * links + 2)
    assert (a @ y)[rows] == pytest.approx(expected, rel=1e-4, abs=1e-12), f'seed {seed}'
    if damping > 0.0 or hook > 0.0:  # felt well beyond the tolerance: the check covers it
        unbent, _, _ = plant_model(configure(replace(sheet, rope_joint_damping=0.0,
                                                     rope_joint_stiffness=0.0,
                                                     hook_joint_damping=0.0), 2.0))
        change = np.abs((unbent @ y)[rows] - expected)
        assert np.max(change / np.abs(expected)) > 1e-2


@pytest.mark.parametrize('sensor', ['rope_top', 'payload_chord'])
def test_the_linearised_sensor_is_the_structured_plants_near_rest(sensor):
    config = configure(DataSheet(hook_mass=200.0, rigging_length=0.5, rope_mass=50.0,
                                 rope_links=4, swing_sensor=sensor), 2.0)
    _, _, c = plant_model(config)
    plant = StructuredPlant(config.crane, config.plant, Disturbance(config.disturbance),
                            (0.0, 0.0, 0.0, 0.0), 0.002)
    links = plant.chain.links
    rng = np.random.default_rng(4)
    y = 1e-6 * rng.standard_normal(c.shape[1])
    plant.position, plant.velocity = float(y[0]), float(y[links + 1])
    plant.angles, plant.rates = y[1:links + 1], y[links + 2:2 * links + 2]
    assert c @ y == pytest.approx(plant.sensed_state, rel=1e-6, abs=1e-18)
    assert (c[2, 1] == 1.0) == (sensor == 'rope_top')


def test_a_data_sheet_refuses_an_unknown_swing_sensor():
    with pytest.raises(ConfigError, match="swing_sensor = 'camera' must be one of rope_top"):
        DataSheet(swing_sensor='camera')


def test_the_paper_data_sheet_gives_the_paper_design():
    candidate = choose_pole(DataSheet())
    controller = candidate.config.controller
    assert controller.gains == pytest.approx((-16.0, -32.0, -24.0, -8.0))
    assert (controller.filter_gain, controller.window) == pytest.approx((1.0, 10.0))
    worst = candidate.worst
    assert worst.stable and worst.phase > 45.0 and worst.gain > 6.0


def test_the_baselines_defaults_are_the_laws_constants():
    design = BaselineParameters()
    assert design.lqr_max_deviations == baselines.LQR_MAX_DEVIATIONS
    assert design.lqr_max_force == baselines.LQR_MAX_FORCE
    assert (design.energy_position_gain, design.energy_damping_gain,
            design.energy_swing_coupling) == (baselines.ENERGY_POSITION_GAIN,
                                              baselines.ENERGY_DAMPING_GAIN,
                                              baselines.ENERGY_SWING_COUPLING)
    assert (design.pid_bandwidth, design.smc_pole, design.smc_damping,
            design.smc_switching_gain, design.smc_boundary_layer,
            design.smc_reaching_gain) == (
        industrial.PID_BANDWIDTH, industrial.SMC_POLE, industrial.SMC_DAMPING,
        industrial.SMC_SWITCHING_GAIN, industrial.SMC_BOUNDARY_LAYER,
        industrial.SMC_REACHING_GAIN)


def _run(config, delay, duration):
    config = config.with_parameters(faults={'input_delay': delay})
    try:
        result = simulate(config, duration=duration)
    except SimulationDiverged:
        return None
    return result


def test_the_stated_delay_margin_holds_in_simulation():
    # the paper's crane behind a 100 ms delay and a 0.1 s drive lag
    sheet = DataSheet(delay=0.1, drive_time_constant=0.1)
    candidate = choose_pole(sheet)
    worst = candidate.worst
    period = 1.0 / sheet.rate
    kept = sheet.delay + (worst.delay_periods - 2) * period  # the margin minus a bit
    assert kept - sheet.delay > 0.5 * worst.delay
    result = _run(candidate.config, round(kept / period) * period, 40.0)
    assert result is not None
    assert set(np.unique(result['mode'])) == {MODE_CODES['running']}
    assert np.max(np.abs(result.payload_swing)) < math.radians(10.0)
    lost = sheet.delay + 2.0 * worst.delay  # about twice the margin
    result = _run(candidate.config, round(lost / period) * period, 40.0)
    assert result is None or MODE_CODES[RUNAWAY] in set(np.unique(result['mode']))


def test_design_writes_a_checked_params_file(tmp_path, capsys):
    out = tmp_path / 'designed.yaml'
    sheet = tmp_path / 'sheet.yaml'
    sheet.write_text('datasheet:\n  trolley_mass: 4660\n  rated_load: 800\n', encoding='utf-8')
    assert main(['design', str(sheet), '--check-duration', '20', '--out', str(out),
                 '--report', str(tmp_path / 'design.json')]) == 0
    config = load_config(out)
    assert config.controller.gains == pytest.approx((-16.0, -32.0, -24.0, -8.0))
    assert config.safety.max_effort == 2.0e4 and config.adaptation.projection == 'datasheet'
    assert 'delay margin' in out.read_text(encoding='utf-8')
    assert (tmp_path / 'design.json').exists()


def test_design_refuses_in_one_line(tmp_path, capsys):
    # a heavy 19-link rope: no pole keeps the linearised loop stable (docs/derivation.md, D27)
    out = tmp_path / 'designed.yaml'
    assert main(['design', '--rope-length', '10', '--rope-mass', '1500', '--rope-links', '19',
                 '--trolley-mass', '10000', '--rated-load', '45000', '--hook-mass', '10000',
                 '--drive-force', '1e5', '--rate', '20', '--check-duration', '10', '--out',
                 str(out)]) == 1
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and 'refused' in error[0]
    assert not out.exists()


CONTAINER_CRANE = DataSheet(  # issue 29's heavy container crane, the toolbox's rope bending
    trolley_mass=10000.0, rated_load=45000.0, hook_mass=7000.0, rigging_length=2.0,
    rope_length=10.0, rope_mass=200.0, rope_links=19, drive_force=1.0e5,
    drive_time_constant=0.1, rate=20.0, delay=0.1, speed=3.5, travel=28.0, move_period=80.0,
    rope_joint_damping=91.7, rope_joint_stiffness=45.8)


@pytest.mark.slow
@pytest.mark.parametrize('sensor', ['rope_top', 'payload_chord'])
def test_the_heavy_rope_crane_is_designed_once_its_hook_joint_is_damped(sensor):
    """The empty hook's string mode and the hook mode need the hook's joint (D22, D27)."""
    free = replace(CONTAINER_CRANE, swing_sensor=sensor)
    with pytest.raises(DesignError, match='no reference-model pole'):
        choose_pole(free)
    candidate = choose_pole(replace(free, hook_joint_damping=2000.0))
    for margins in candidate.margins.values():
        # measured: PM 29.9-32.4 deg, GM +6.2 to +7.8 dB, delay margin 0.149-0.199 s (D27)
        assert margins.stable and margins.phase > 25.0 and margins.gain_up > 5.0
        assert margins.delay > CONTAINER_CRANE.delay  # as much delay again is kept


def test_a_bad_data_sheet_is_a_configuration_error(tmp_path):
    sheet = tmp_path / 'sheet.yaml'
    sheet.write_text('datasheet:\n  trolley_mas: 4660\n', encoding='utf-8')
    assert main(['design', str(sheet)]) == 2
    with pytest.raises(ConfigError, match='whole number of periods'):
        DataSheet(delay=0.015)
