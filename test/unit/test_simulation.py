"""core.simulation.simulation: the sample schedule, torques, losses, energy and ghosts."""

from dataclasses import replace
import math

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols
from dpend_ros.core.control import swingup
from dpend_ros.core.model import ensemble_numba, physics
from dpend_ros.core.simulation import hardware
from dpend_ros.core.simulation.simulation import BlowUpError, InitialConditions, Simulation
from dpend_ros.core.validate import check_publish_rate
from needs import need
import numpy as np
import pytest

PARAMS = physics.Params(m1=1.0, m2=2.0, l1=1.0, l2=0.7)
START = InitialConditions(1.0, -0.5, 0.3, -0.2)


GHOST_START = InitialConditions(2.0, 2.5, 0.0, 0.0)
GHOST_LOSSY = physics.Params(b1=0.05, cf2=0.02)


def test_samples_fall_on_whole_steps():
    sim = Simulation(PARAMS, START, dt=1e-3, publish_rate=100.0)
    samples = sim.advance(1.0, 10**6)
    assert [round(s.t / 1e-3) for s in samples] == list(range(10, 1001, 10))
    assert samples[-1].t == 1.0
    assert [s.index for s in samples] == list(range(100))


def test_rates_that_do_not_divide_keep_their_average():
    sim = Simulation(PARAMS, START, dt=1e-3, publish_rate=30.0)
    samples = sim.advance(10.0, 10**6)
    assert len(samples) == 300
    gaps = {round((b.t - a.t) / 1e-3) for a, b in zip(samples, samples[1:])}
    assert gaps == {33, 34}


def test_advance_stops_at_max_steps_and_at_the_target():
    sim = Simulation(PARAMS, START, dt=1e-3)
    sim.advance(math.inf, 25)
    assert sim.time == pytest.approx(0.025)
    sim.advance(0.0304, 10**6)
    assert sim.time == pytest.approx(0.030)


def test_state_matches_the_physics_module():
    sim = Simulation(PARAMS, START, dt=1e-3, integrator='gl4')
    sim.advance(0.5, 10**6)
    initial = physics.state_from_omega(1.0, -0.5, 0.3, -0.2, PARAMS)
    assert sim.state == physics.integrate(initial, PARAMS, 1e-3, 500, 'gl4')


def run_in_chunks(sim, until, max_steps):
    """Advance ``sim`` to ``until`` (s), max_steps a call; return its samples and end."""
    samples, error = [], None
    while sim.time + sim.dt <= until + 1e-9 * sim.dt:
        try:
            samples += sim.advance(until, max_steps)
        except ArithmeticError as caught:
            samples += caught.samples
            error = str(caught)
            break
    return samples, error, sim.state, sim.time, sim.work


@pytest.mark.parametrize('integrator', ['rk4', 'gl4'])
@pytest.mark.parametrize('start, dt, rate, until', [
    (START, 1e-3, 100.0, 0.5),
    (START, 1e-3, 30.0, 0.4037),  # 33 and 34 steps a sample, an end between samples
    (InitialConditions(2.0, 2.5, 1e60, 0.0), 0.1, 2.5, 2.0),  # rk4 fails in its 2nd step
    (InitialConditions(2.0, 2.5, 20.0, 0.0), 0.1, 5.0, 5.0),  # loses its energy balance
])
def test_free_steps_in_one_loop_are_the_steps_one_at_a_time(
        integrator, start, dt, rate, until):
    # max_steps 1 takes the per-step loop; a whole stretch to a sample, the tight loop.
    def sim():
        return Simulation(physics.Params(), start, dt=dt, publish_rate=rate,
                          integrator=integrator)

    one_at_a_time = run_in_chunks(sim(), until, 1)
    for chunk in (7, 10 ** 6):
        assert run_in_chunks(sim(), until, chunk) == one_at_a_time
    samples, error, state, time, _ = one_at_a_time
    if start is START:
        assert error is None and len(samples) == int(until * rate)
        initial = physics.state_from_omega(1.0, -0.5, 0.3, -0.2, physics.Params())
        assert state == physics.integrate(initial, physics.Params(), dt, round(time / dt),
                                          integrator)
    else:
        assert error is not None and state == (samples[-1].state if samples else sim().state)


def test_parameter_change_keeps_angles_and_velocities():
    sim = Simulation(PARAMS, START)
    sim.advance(0.2, 10**6)
    before = sim.sample()
    sim.set_params(physics.Params(m1=3.0, m2=0.5, l1=1.2, l2=0.4))
    after = sim.sample()
    assert after.state[:2] == before.state[:2]
    assert after.omega == pytest.approx(before.omega, abs=1e-12)
    assert after.state[2:] != before.state[2:]
    assert sim.h0 == after.hamiltonian


def test_retime_and_reset_keep_time_running_forward():
    sim = Simulation(PARAMS, START, dt=1e-3, publish_rate=100.0)
    sim.advance(0.105, 10**6)
    sim.retime(2e-3, 50.0)
    samples = sim.advance(0.5, 10**6)
    assert samples[0].t == pytest.approx(0.125)
    assert all(round((b.t - a.t) / 2e-3) == 10 for a, b in zip(samples, samples[1:]))
    t = sim.time
    first = sim.reset(InitialConditions(0.25, 0.0, 0.0, 1.5))
    assert first.t == t and first.episode == 1
    assert first.omega == pytest.approx((0.0, 1.5), abs=1e-12)
    assert sim.next_sample_time() == pytest.approx(t + 0.02)


def test_publish_rate_limits():
    assert check_publish_rate(1000.0, 1e-3) == 1000.0
    for rate in (0.0, -1.0, math.nan, math.inf, 1000.1):
        with pytest.raises(ValueError, match='publish_rate'):
            check_publish_rate(rate, 1e-3)


LOSSY = physics.Params(m1=1.0, m2=2.0, l1=1.0, l2=0.7, b1=0.2, b2=0.1, cf1=0.05, cf2=0.05)


def test_no_torque_and_no_loss_keep_w_exactly_zero():
    sim = Simulation(PARAMS, START)
    samples = sim.advance(2.0, 10**6)
    assert all(s.work == 0.0 and s.tau == (0.0, 0.0) for s in samples)
    initial = physics.state_from_omega(1.0, -0.5, 0.3, -0.2, PARAMS)
    assert sim.state == physics.integrate(initial, PARAMS, 1e-3, 2000)


def test_effort_applies_from_the_next_step_and_every_sample_tells_it():
    sim = Simulation(LOSSY, START, command_timeout=0.0)
    sim.advance(0.105, 10**6)  # between two samples: the command applies at once
    state, work = sim.state, sim.work
    sim.set_effort((2.0, -1.0))
    samples = sim.advance(0.2, 10**6)
    expected, work = physics.integrate_forced(state, LOSSY, 1e-3, 95, (2.0, -1.0), work)
    assert sim.state == expected and sim.work == work
    assert all(s.tau == (2.0, -1.0) for s in samples)
    assert abs(sim.energy_error()) < 1e-10


def test_a_command_on_a_published_state_waits_one_step():
    sim = Simulation(LOSSY, START, command_timeout=0.0)
    last = sim.advance(0.1, 10**6)[-1]
    assert last.tau == (0.0, 0.0)
    sim.set_effort((1.0, 1.0))
    sim.advance(0.1, 10**6)
    assert sim.time == last.t, 'no step due yet, so the command is still pending'
    sim.advance(0.11, 10**6)
    state, _ = physics.integrate_forced(last.state, LOSSY, 1e-3, 1, (0.0, 0.0))
    state, _ = physics.integrate_forced(state, LOSSY, 1e-3, 9, (1.0, 1.0))
    assert sim.state == state


def test_a_command_on_a_published_state_is_told_by_the_next_sample_at_a_sample_a_step():
    """At publish_rate 1/dt the step it waits for ends at a sample: that sample tells it."""
    sim = Simulation(LOSSY, START, publish_rate=1000.0, command_timeout=0.0)
    last = sim.advance(0.01, 10**6)[-1]
    sim.set_effort((1.0, 1.0))
    first, second = sim.advance(0.012, 10**6)
    state, _ = physics.integrate_forced(last.state, LOSSY, 1e-3, 1, (0.0, 0.0))
    assert first.state == state and first.tau == (1.0, 1.0)
    state, _ = physics.integrate_forced(state, LOSSY, 1e-3, 1, (1.0, 1.0))
    assert second.state == state and second.tau == (1.0, 1.0)
    assert first.applied == (0.0, 0.0) and second.applied == (1.0, 1.0)


def test_clamp_passive_joint_and_new_limits():
    sim = Simulation(PARAMS, START, max_effort=(0.0, 3.0), command_timeout=0.0)
    sim.advance(0.005, 10**6)
    command = sim.set_effort((5.0, -7.0))
    assert command.tau == (0.0, -3.0) and command.clamped and command.limits == (0.0, 3.0)
    assert sim.advance(0.01, 10**6)[-1].tau == (0.0, -3.0)
    sim.set_max_effort((1.0, 10.0))
    assert sim.advance(0.02, 10**6)[-1].tau == (1.0, -7.0)
    with pytest.raises(ValueError, match='max_effort must be two finite numbers >= 0'):
        sim.set_max_effort((1.0, -1.0))


def test_command_times_out_in_simulated_time():
    sim = Simulation(PARAMS, START, command_timeout=0.05)
    sim.advance(0.0005, 10**6)
    sim.set_effort((1.0, 0.0))
    samples = sim.advance(0.2, 10**6)
    held = [s.t for s in samples if s.tau == (1.0, 0.0)]
    assert held == pytest.approx([0.01, 0.02, 0.03, 0.04])
    assert samples[-1].tau == (0.0, 0.0) and sim.timeouts == 1
    sim.set_command_timeout(0.0)
    sim.set_effort((1.0, 0.0))
    assert sim.advance(5.0, 10**6)[-1].tau == (1.0, 0.0) and sim.timeouts == 1


def test_energy_baseline_moves_with_h_only():
    sim = Simulation(LOSSY, START)
    sim.advance(0.5, 10**6)
    work = sim.work
    assert work < 0.0, 'damping and friction take energy out'
    sim.set_params(physics.Params(m1=1.0, m2=2.0, l1=1.0, l2=0.7, b1=0.4))
    assert sim.work == work, 'a change of damping keeps the balance going'
    sim.set_params(physics.Params(m1=1.0, m2=1.5, l1=1.0, l2=0.7, b1=0.4))
    assert sim.work == 0.0 and sim.h0 == physics.hamiltonian(sim.state, sim.params)
    sim.advance(1.0, 10**6)
    assert abs(sim.energy_error()) < 1e-9


# Lockstep ------------------------------------------------------------------------------


def run(sim, seconds):
    samples = []
    while sim.time < seconds - 1e-12:
        samples += sim.advance(seconds, 10 ** 6)
    return samples


@pytest.mark.parametrize('integrator, backend', [
    ('rk4', 'numba'), ('rk4', 'scalar'), ('gl4', 'scalar')])  # numba steps rk4 only
def test_a_ghost_at_no_offset_is_the_pendulum_bit_for_bit(integrator, backend, monkeypatch):
    if backend == 'numba':
        need(ensemble_numba.available(), 'numba is not installed: pip install numba')
    monkeypatch.setenv(ensemble_numba.SWITCH, '1' if backend == 'numba' else '0')
    sim = Simulation(GHOST_LOSSY, GHOST_START, integrator=integrator, command_timeout=0.0)
    sim.set_ghosts(3, 0.0)
    # The ghosts run on the backend asked for (a few ghosts: numba, or the scalar core).
    assert sim.ghost_backend == backend
    sim.set_effort((0.5, -0.2))
    run(sim, 1.0)
    sim.set_params(physics.Params(m2=2.0, l1=0.8, b2=0.01))
    run(sim, 2.0)
    sim.set_effort((0.0, 0.0))  # back to the free step
    samples = run(sim, 3.0)
    sim.retime(5e-4, 200.0)
    samples += run(sim, 3.5)
    for sample in samples:
        assert all(g == sample.state[:2] for g in sample.ghosts)
    assert all(tuple(g) == sim.state for g in sim.ghost_states())
    # Reset restarts them from the initial conditions too.
    first = sim.reset()
    assert all(g == first.state[:2] for g in first.ghosts)


def test_ghosts_follow_their_own_trajectories_and_separate():
    offset = 1e-6
    sim = Simulation(physics.Params(), GHOST_START)
    sim.set_ghosts(10, offset)
    samples = run(sim, 8.0)
    params = physics.Params()
    step = physics.make_rk4_step(params, 1e-3)
    ghost = physics.state_from_omega(2.0, 2.5 + 4 * offset, 0.0, 0.0, params)
    for _ in range(round(8.0 / 1e-3)):
        ghost = step(ghost)
    assert tuple(sim.ghost_states()[3]) == ghost  # ghost 4 is its own scalar run
    first, last = samples[0], samples[-1]
    spread = [max(abs(g[1] - s.state[1]) for g in s.ghosts) for s in (first, last)]
    assert spread[0] < 2e-5 and spread[1] > 1e-2  # a micro-radian grows past 0.01 rad


@pytest.mark.parametrize('count, offset, message', [
    (-1, 1e-6, 'ghosts must be a whole number within [0, 1000]'),
    (1001, 1e-6, 'ghosts must be a whole number'),
    (2, math.nan, 'ghost_offset must be a finite number'),
    (2, 2.0, 'within [-1, 1] rad'),
])
def test_bad_ghost_settings_are_refused(count, offset, message):
    sim = Simulation(physics.Params(), GHOST_START)
    with pytest.raises(ValueError, match=message.replace('[', r'\[')):
        sim.set_ghosts(count, offset)


# Blow-ups: nothing unsound is ever published ---------------------------------------------

@pytest.mark.parametrize('integrator', ['rk4', 'gl4'])
@pytest.mark.parametrize('omega1', [1000.0, 1e150])
def test_a_state_that_blows_up_is_refused_and_the_last_sound_one_kept(integrator, omega1):
    # The case: dt = 0.1 and initial_omega1 = 1000 are each allowed, and RK4 gave
    # NaN by the third step; 1e150 overflows inside the step itself.
    sim = Simulation(physics.Params(), InitialConditions(2.0, 2.5, omega1, 0.0), dt=0.1,
                     publish_rate=10.0, integrator=integrator)
    start = sim.state
    with pytest.raises((BlowUpError, physics.ConvergenceError)) as caught:
        sim.advance(1.0, 10 ** 6)
    assert caught.value.samples == []
    assert sim.state == start and sim.time == 0.0 and sim.work == 0.0
    if isinstance(caught.value, BlowUpError):
        text = str(caught.value)
        assert 'dt = 0.1 s' in text and 'm1 = 1.0 kg' in text and 'smaller dt' in text
        assert 'phi1 = ' in text and 'last sound state, at t = 0 s, is kept' in text


def test_a_lost_energy_balance_is_a_blow_up_and_the_samples_before_it_go_out():
    sim = Simulation(physics.Params(), InitialConditions(2.0, 2.5, 20.0, 0.0), dt=0.1,
                     publish_rate=10.0)
    with pytest.raises(BlowUpError, match='the energy balance is lost') as caught:
        sim.advance(5.0, 10 ** 6)
    sound = caught.value.samples
    assert len(sound) == 2 and [s.t for s in sound] == pytest.approx([0.1, 0.2])
    assert sim.state == sound[-1].state and sim.time == sound[-1].t
    assert sim.at_published_sample(), 'the state kept is the last one published'
    for sample in sound:
        assert all(map(math.isfinite, sample.state))


def test_a_reset_with_a_smaller_dt_recovers_from_a_blow_up():
    sim = Simulation(physics.Params(), InitialConditions(2.0, 2.5, 20.0, 0.0), dt=0.1,
                     publish_rate=10.0)
    with pytest.raises(BlowUpError):
        sim.advance(5.0, 10 ** 6)
    sim.retime(1e-3, 100.0)
    sim.reset()
    samples = sim.advance(sim.time + 1.0, 10 ** 6)
    assert len(samples) == 100 and abs(sim.energy_error()) < 1e-4


def test_ghosts_and_the_pendulum_stay_in_step_when_a_step_fails():
    # gl4 at a dt its iteration cannot solve: the pendulum's step fails first, and the
    # ghosts (stepped after it) never move ahead of it.
    sim = Simulation(physics.Params(), GHOST_START, dt=1e-3, integrator='gl4')
    sim.set_ghosts(2, 0.0)
    sim.advance(0.05, 10 ** 6)
    sim._step = physics.make_gl4_step(sim.params, 2.0)  # far too large to converge
    with pytest.raises(physics.ConvergenceError):
        sim.advance(1.0, 10 ** 6)
    assert [tuple(g) for g in sim.ghost_states()] == [sim.state, sim.state]


def test_an_ideal_sensor_measures_the_true_state():
    sim = Simulation(PARAMS, START, dt=1e-3, publish_rate=100.0)
    for s in sim.advance(0.5, 10**6):
        assert s.measured == s.state[:2] + s.omega


def test_the_sensor_delays_by_whole_samples_and_adds_encoder_noise_reproducibly():
    def run(seed, noise=(0.0, 0.0, 0.0, 0.0), delay=0.03):
        sim = Simulation(PARAMS, START, dt=1e-3, publish_rate=100.0)
        sim.set_sensor(noise, delay, seed)
        return [sim.sample()] + sim.advance(1.0, 10**6)
    delayed = run(0)
    for k in range(3, len(delayed)):  # 0.03 s at 100 Hz: three samples behind
        truth = delayed[k - 3]
        assert delayed[k].measured == truth.state[:2] + truth.omega
    assert all(s.measured == delayed[0].measured for s in delayed[:4])
    noisy, again, other = (run(seed, (0.0, 0.01, 0.0, 0.1), 0.0) for seed in (5, 5, 6))
    assert [s.measured for s in noisy] == [s.measured for s in again]
    assert [s.measured for s in noisy] != [s.measured for s in other]
    for s in noisy:
        assert s.measured[0] == s.state[0], 'no noise on q1, so none on phi1'
        assert abs((s.measured[1] - s.measured[0]) - (s.state[1] - s.state[0])) < 0.06
    # The true state is not touched by the sensor.
    assert [s.state for s in noisy] == [s.state for s in other]


def test_a_reset_restarts_the_sensors_history_and_draws_the_episodes_own_noise():
    sim = Simulation(PARAMS, START, dt=1e-3, publish_rate=100.0)
    sim.set_sensor((0.0, 0.0, 0.1, 0.1), 0.02, 3)
    first = [sim.sample()] + sim.advance(0.3, 10**6)
    restart = [sim.reset()] + sim.advance(sim.time + 0.3, 10**6)
    assert restart[0].measured[:2] == restart[0].state[:2], 'no history across a reset'
    assert [s.measured for s in restart] != [s.measured for s in first]
    with pytest.raises(ValueError, match='measurement_noise must be four'):
        sim.set_sensor((0.0, -1.0, 0.0, 0.0), 0.0, 0)


def test_the_actuator_in_the_sim_is_the_leaderboards_loop_bit_for_bit():
    # Lockstep by hand, as dpend_sim runs it: one command per sample, one step per sample.
    proto = protocols.protocol('v2', 'pendubot')
    pulses = [(1.0, 0.05, 1.5, 0), (2.5, 0.08, -1.0, 1)]
    sim = Simulation(proto.params, InitialConditions(), dt=proto.dt,
                     publish_rate=1.0 / proto.dt, integrator=proto.integrator,
                     max_effort=proto.limits,
                     command_timeout=0.0)
    sim.hold_commands(True)
    sim.set_sensor((0.0, 0.0, 0.1, 0.1), 2 * proto.dt, 4)
    sim.set_actuator(0.6, (0.2, 0.0), pulses, 4)

    def controller():
        return swingup.Controller(proto.params, proto.robot, proto.dt, proto.limits,
                                  entries.SWINGUP_GAINS[('v2', 'pendubot')])
    control = controller()
    sample = sim.sample()
    samples = [sample]
    for _ in range(1500):
        sim.apply_effort(sim.clamp(control.torques(*sample.measured)))
        sample, = sim.advance(sim.time + proto.dt, 2)
        samples.append(sample)
    sensor = hardware.Sensor((0.0, 0.0, 0.1, 0.1), 2 * proto.dt, proto.dt, 4)
    actuator = hardware.Actuator(proto.limits, 0.6, (0.2, 0.0), pulses, (4, 1))
    trial = protocols.run_trial(controller(), replace(proto, t_final=1500 * proto.dt),
                                sensor, actuator)
    joint = np.array([hardware.to_joint(*s.state[:2], *s.omega) for s in samples])
    np.testing.assert_array_equal(joint[:-1], trial.x)
    np.testing.assert_array_equal(joint[-1], trial.x_final)
    np.testing.assert_array_equal([s.applied for s in samples[1:]], trial.u)
    assert samples[0].applied == (0.0, 0.0)
    # W holds the work of what was applied, pulses included: the balance keeps to RK4's
    # error at dt = 2 ms (the energies are of order 1 J).
    assert abs(sim.energy_error()) < 1e-6


def test_the_actuator_repeats_per_episode_and_survives_a_blow_up():
    def run(sim, seconds):
        sim.apply_effort(sim.clamp((1.0, 0.5)))
        return [s.applied for s in sim.advance(sim.time + seconds, 10 ** 6)]
    sim = Simulation(PARAMS, START, dt=1e-3, publish_rate=100.0)
    sim.hold_commands(True)
    sim.set_actuator(0.5, (0.3, 0.3), [(0.2, 0.02, 2.0, 1)], 7)
    first = run(sim, 0.5)
    assert first[0] != first[1] and max(abs(a[1]) for a in first) > 2.0, 'noise and pulse'
    sim.reset()
    second = run(sim, 0.5)
    assert second != first, 'episode 1 draws from its own stream'
    sim.set_actuator(0.5, (0.3, 0.3), [(0.2, 0.02, 2.0, 1)], 6)  # episode 1, seed 6 + 1
    again = Simulation(PARAMS, START, dt=1e-3, publish_rate=100.0)
    again.hold_commands(True)
    again.set_actuator(0.5, (0.3, 0.3), [(0.2, 0.02, 2.0, 1)], 7)
    assert run(again, 0.5) == first
    # A blow-up returns the actuator to the last sound sample with the state.
    sim.reset()
    good = run(sim, 0.2)
    snapshot = sim.state, sim.time
    sim._step = sim._forced_step = lambda state, *tau: ((math.nan,) * 4, 0.0)
    with pytest.raises(BlowUpError):
        sim.advance(sim.time + 0.1, 10 ** 6)
    assert (sim.state, sim.time) == snapshot
    sim._build_steps()
    resumed = [s.applied for s in sim.advance(sim.time + 0.3, 10 ** 6)]
    replay = Simulation(PARAMS, START, dt=1e-3, publish_rate=100.0)
    replay.hold_commands(True)
    replay.reset()
    replay.reset()
    replay.set_actuator(0.5, (0.3, 0.3), [(0.2, 0.02, 2.0, 1)], 6)
    assert run(replay, 0.5) == good + resumed
    with pytest.raises(ValueError, match='torque_response'):
        sim.set_actuator(0.0)
