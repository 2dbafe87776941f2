"""The simulated plant's faults (core/plant.py): input delay, saturation, mass step, noise."""

from crane_adaptive.core.plant import PlantSimulator
import numpy as np
import pytest


def test_the_drive_delays_and_saturates_the_command(paper_config):
    config = paper_config.with_parameters(faults={'input_delay': 0.05, 'actuator_limit': 250.0})
    plant = PlantSimulator(config, 100.0)
    commands = [100.0, 200.0, 300.0, -400.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    applied = []
    for command in commands:
        plant.advance(command)
        applied.append(plant.applied_force)
    assert applied == [0.0] * 5 + [100.0, 200.0, 250.0, -250.0]


def test_the_payload_mass_steps_at_its_time(paper_config):
    config = paper_config.with_parameters(faults={'payload_step_time': 0.05,
                                                  'payload_step_factor': 1.5})
    plant = PlantSimulator(config, 100.0)
    masses = []
    for _ in range(8):
        plant.advance(0.0)
        masses.append(plant.plant.crane.payload_mass)
    assert masses == [800.0] * 5 + [1200.0] * 3


def test_the_sensors_add_noise_and_drop_out(paper_config):
    noise = (0.01, 0.002)
    config = paper_config.with_parameters(faults={'noise_std': noise, 'noise_seed': 7,
                                                  'dropout_start': 1.0, 'dropout_duration': 0.5})
    plant = PlantSimulator(config, 100.0)
    errors, missing = [], []
    for step in range(3000):
        measured = plant.measurement()
        if measured is None:
            missing.append(step)
        else:
            errors.append(np.subtract(measured, plant.state))
        plant.advance(0.0)
    assert missing == list(range(100, 150))
    errors = np.array(errors)
    assert errors[:, 0].std() == pytest.approx(noise[0], rel=0.1)
    assert errors[:, 2].std() == pytest.approx(noise[1], rel=0.1)
    assert (errors[:, [1, 3]] == 0.0).all()  # velocities are measured clean
    again = PlantSimulator(config, 100.0)
    assert again.measurement() == PlantSimulator(config, 100.0).measurement()  # seeded
