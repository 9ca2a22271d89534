"""core.hardware: the sensor's delay and noise, the actuator's response, noise and pulses."""

import math

from dpend_ros.core.simulation import hardware
import numpy as np
import pytest


def test_an_ideal_sensor_passes_the_state_through():
    sensor = hardware.Sensor(period=0.002)
    assert sensor.measure(0.1, 0.2, 0.3, 0.4) == (0.1, 0.2, 0.3, 0.4)


def test_the_delay_is_whole_control_periods_and_starts_from_the_first_state():
    sensor = hardware.Sensor(delay=0.006, period=0.002)
    seen = [sensor.measure(float(k), 0.0, 0.0, 0.0)[0] for k in range(8)]
    assert seen == [0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0]  # 3 periods behind


def test_noise_is_on_the_encoders_and_seeded():
    sensor = hardware.Sensor((0.0, 0.1, 0.0, 0.0), period=0.002, seed=5)
    draws = np.array([sensor.measure(1.0, 1.5, 0.0, 0.0) for _ in range(4000)])
    assert np.all(draws[:, 0] == 1.0), 'no noise on q1, so none on phi1'
    assert np.std(draws[:, 1] - draws[:, 0]) == pytest.approx(0.1, rel=0.1)
    again = hardware.Sensor((0.0, 0.1, 0.0, 0.0), period=0.002, seed=5)
    assert again.measure(1.0, 1.5, 0.0, 0.0) == tuple(draws[0])


def test_the_response_filter_clamp_and_pulses_follow_the_dfki_order():
    actuator = hardware.Actuator((2.0, 0.0), response=0.5,
                                 pulses=[hardware.Pulse(1.0, 0.1, 3.0, 1)])
    assert actuator.apply((4.0, 1.0), 0.0) == (2.0, 0.0)  # 0 + 0.5 (4 - 0), clamped
    assert actuator.apply((4.0, 1.0), 0.0) == (2.0, 0.0)
    # At the pulse's centre the elbow, passive, still gets the pulse after its clamp.
    tau = actuator.apply((0.0, 0.0), 1.0)
    assert tau == (1.0, 3.0)
    # The filter's last torque includes the pulse, as the dfki simulator's does.
    assert actuator.apply((0.0, 0.0), 5.0) == (0.5, 0.0)
    assert hardware.pulse_torques([hardware.Pulse(1.0, 0.1, 3.0, 0)], 1.1) == (
        pytest.approx(3.0 * math.exp(-0.5)), 0.0)


@pytest.mark.parametrize('make, message', [
    (lambda: hardware.Sensor((0.1, 0.1, -0.1, 0.0)), 'measurement_noise must be four'),
    (lambda: hardware.Sensor(delay=-1.0),
     r'measurement_delay must be a finite number within \[0, 10\]'),
    (lambda: hardware.Actuator((1.0, 1.0), response=0.0), r'torque_response must be within'),
    (lambda: hardware.Actuator((1.0, 1.0), response=2.5), r'within \(0, 2\]'),
    (lambda: hardware.Actuator((1.0, 1.0), noise=(math.nan, 0.0)), 'torque_noise'),
    (lambda: hardware.Actuator((1.0, 1.0), pulses=[1.0, 0.1, 2.0]), 'groups of four'),
    (lambda: hardware.Actuator((1.0, 1.0), pulses=[(1.0, 0.0, 2.0, 0)]),
     'perturbation 0 width must be a finite number > 0'),
    (lambda: hardware.Actuator((1.0, 1.0), pulses=[(1.0, 0.1, 2.0, 2)]),
     'perturbation 0 joint must be 0'),
])
def test_bad_models_are_named(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_an_episode_draws_from_its_seed_modulo_the_range_so_any_seed_can_be_given():
    assert hardware.episode_seed(5, 3) == 8
    assert hardware.episode_seed(hardware.MAX_SEED, 1) == 0
    # A sim at episode 7 given noise_seed (s - 7) mod 2^31 draws episode 7 from s.
    for seed, episode in ((0, 7), (3, 1), (hardware.MAX_SEED, 2)):
        noise_seed = (seed - episode) % (hardware.MAX_SEED + 1)
        assert hardware.episode_seed(noise_seed, episode) == seed
        given = hardware.episode_sensor((0.1,) * 4, 0.0, 0.002, noise_seed, episode)
        direct = hardware.Sensor((0.1,) * 4, period=0.002, seed=seed)
        assert given.measure(0.0, 0.0, 0.0, 0.0) == direct.measure(0.0, 0.0, 0.0, 0.0)
