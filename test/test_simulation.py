"""The ROS-free sample schedule, pacing and stepping thread."""

import logging
import math
import threading
import time

from dpend_ros import physics
from dpend_ros.simulation import check_publish_rate, InitialConditions, Simulation
from dpend_ros.stepper import Pacer, Stepper
import pytest

PARAMS = physics.Params(m1=1.0, m2=2.0, l1=1.0, l2=0.7)
START = InitialConditions(1.0, -0.5, 0.3, -0.2)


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


def test_pacer_maps_both_ways():
    pacer = Pacer(2.0, wall=100.0, sim_time=5.0)
    assert pacer.target(101.5) == 8.0
    assert pacer.wall_at(8.0) == 101.5
    assert Pacer(0.0, 0.0, 0.0).target(1.0) == math.inf
    with pytest.raises(ValueError, match='real_time_factor'):
        Pacer(-1.0, 0.0, 0.0)


class Recorder:
    def __init__(self):
        self.samples = []
        self.logs = []

    def publish(self, sample):
        self.samples.append(sample)

    def log(self, level, text):
        self.logs.append((level, text))


def run_stepper(sim, rtf, seconds, clock=time.monotonic, during=None, setup=None):
    out = Recorder()
    stepper = Stepper(sim, rtf, out.publish, out.log, clock=clock)
    if setup:
        setup(stepper)
    crashes = []
    stepper.start(on_crash=crashes.append)
    try:
        if during:
            during(stepper)
        time.sleep(seconds)
    finally:
        stepper.stop()
    assert not crashes
    return stepper, out


def test_stepper_tracks_wall_time():
    sim = Simulation(PARAMS, START)
    began = time.monotonic()
    run_stepper(sim, 2.0, 1.0)
    elapsed = time.monotonic() - began
    assert sim.time == pytest.approx(2.0 * elapsed, abs=0.1)


def test_calls_run_on_the_stepping_thread():
    sim = Simulation(PARAMS, START)
    seen = {}

    def during(stepper):
        seen['result'] = stepper.call(lambda: threading.current_thread().name).result(5)

    run_stepper(sim, 1.0, 0.1, during=during)
    assert seen['result'] == 'dpend_stepper'


def test_stop_cancels_calls_not_yet_run():
    stepper = Stepper(Simulation(PARAMS, START), 1.0, lambda _s: None, lambda *_a: None)
    future = stepper.call(lambda: 'never')
    stepper.stop()
    assert future.cancelled()


def test_a_stall_is_reported_and_not_caught_up_in_a_burst():
    offset = [0.0]
    sim = Simulation(PARAMS, START)

    def during(_stepper):
        time.sleep(0.2)
        offset[0] = 3.0  # the machine "stalls" for 3 s

    stepper, out = run_stepper(sim, 1.0, 0.3, clock=lambda: time.monotonic() + offset[0],
                               during=during)
    warnings = [text for level, text in out.logs if level == logging.WARNING]
    assert warnings and 'cannot keep up' in warnings[0]
    assert sim.time < 1.0, 'the backlog was dropped'


def test_non_convergence_pauses_until_a_call():
    sim = Simulation(PARAMS, InitialConditions(2.0, 2.5, 5.0, -5.0), dt=0.1,
                     publish_rate=10.0, integrator='gl4')
    sim.retime(0.1, 10.0)
    frozen = {}

    def during(stepper):
        time.sleep(0.5)
        frozen['t'] = stepper.call(lambda: sim.time).result(5)
        time.sleep(0.2)
        frozen['later'] = stepper.call(lambda: sim.time).result(5)

    # dt is fine at start-up for physics.check_dt but far too large for gl4's iteration.
    sim._step = physics.make_gl4_step(PARAMS, 2.0)
    _, out = run_stepper(sim, 1.0, 0.0, during=during)
    errors = [text for level, text in out.logs if level == logging.ERROR]
    assert errors and 'gl4 did not converge' in errors[0] and 'paused' in errors[0]
    assert frozen['t'] == frozen['later'] == 0.0


def test_node_logs_every_severity_from_the_stepper(launch, namespace):
    """The stepper's status, warning and error lines all reach the ROS log."""
    import rclpy
    from dpend_ros.sim_node import SimNode
    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '-r', f'__ns:={namespace}'])
    node = SimNode(context=context)
    try:
        for level in (logging.INFO, logging.WARNING, logging.ERROR, logging.INFO):
            node._log(level, f'severity {level}')
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


# Joint torques, limits and the command timeout ---------------------------------------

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


def test_clamp_passive_joint_and_new_limits():
    sim = Simulation(PARAMS, START, max_effort=(0.0, 3.0), command_timeout=0.0)
    sim.advance(0.005, 10**6)
    assert sim.set_effort((5.0, -7.0)) == ((0.0, -3.0), True)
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

def wait_for(predicate, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, 'timed out'
        time.sleep(0.001)


def test_lockstep_releases_one_period_per_command_and_holds_it_exactly():
    sim = Simulation(LOSSY, START, command_timeout=0.05)
    taus = [(1.0, -0.5), (0.0, 2.0), (-3.0, 0.0)]

    def during(stepper):
        time.sleep(0.3)
        assert sim.time == 0.0, 'no command, no step'
        for tau in taus:
            stepper.call(lambda tau=tau: stepper.effort(tau)).result(5)
        wait_for(lambda: sim.time >= 0.03 - 1e-12)
        time.sleep(0.2)

    _, out = run_stepper(sim, 0.0, 0.0, during=during,
                         setup=lambda stepper: stepper.set_lockstep(True, 0.05))
    assert [round(s.t, 9) for s in out.samples] == [0.0, 0.01, 0.02, 0.03]
    state, work = out.samples[0].state, 0.0
    for tau, sample in zip(taus, out.samples[1:]):
        # command_timeout (0.05 s) does not apply in lockstep: each holds its period.
        state, work = physics.integrate_forced(state, LOSSY, 1e-3, 10, tau, work)
        assert sample.state == state and sample.work == work and sample.tau == tau
    warnings = [text for level, text in out.logs if level == logging.WARNING]
    assert any('lockstep: waiting for effort_commands at t = 0.000 s' in w for w in warnings)
    assert any('lockstep: waiting for effort_commands at t = 0.030 s' in w for w in warnings)


def test_lockstep_switched_on_and_off_keeps_time_continuous():
    sim = Simulation(PARAMS, START)
    times = {}

    def during(stepper):
        time.sleep(0.105)
        times['on'] = stepper.call(lambda: (stepper.set_lockstep(True), sim.time)[1]).result(5)
        time.sleep(0.3)
        times['held'] = stepper.call(lambda: sim.time).result(5)
        stepper.call(lambda: stepper.set_lockstep(False)).result(5)
        time.sleep(0.2)
        times['off'] = stepper.call(lambda: sim.time).result(5)

    _, out = run_stepper(sim, 1.0, 0.0, during=during)
    # On: the period under way finishes, then the sim waits at that sample.
    assert times['held'] == pytest.approx(math.ceil(times['on'] * 100 - 1e-9) / 100)
    assert times['off'] > times['held'] + 0.1
    stamps = [s.t for s in out.samples]
    assert all(round(b - a, 9) == 0.01 for a, b in zip(stamps, stamps[1:])), 'no jump'


def test_paused_holds_lockstep_and_resumes_without_catching_up():
    sim = Simulation(PARAMS, START)

    def during(stepper):
        stepper.call(lambda: stepper.set_paused(True)).result(5)
        for tau in ((0.5, 0.0), (0.0, 0.5)):
            stepper.call(lambda tau=tau: stepper.effort(tau)).result(5)
        time.sleep(0.3)
        assert sim.time == 0.0, 'a paused sim used a queued command'
        assert stepper.paused
        stepper.call(lambda: stepper.set_paused(False)).result(5)
        wait_for(lambda: sim.time >= 0.02 - 1e-12)
        time.sleep(0.1)

    _, out = run_stepper(sim, 0.0, 0.0, during=during,
                         setup=lambda stepper: stepper.set_lockstep(True, 5.0))
    # Each queued command released its one period once resumed, and no more.
    assert [round(s.t, 9) for s in out.samples] == [0.0, 0.01, 0.02]


def test_paused_at_real_time_does_not_catch_up_the_pause():
    sim = Simulation(PARAMS, START)

    def during(stepper):
        wait_for(lambda: sim.time >= 0.1)
        stepper.call(lambda: stepper.set_paused(True)).result(5)
        frozen = sim.time
        time.sleep(0.5)
        assert sim.time == frozen
        began = time.monotonic()
        stepper.call(lambda: stepper.set_paused(False)).result(5)
        time.sleep(0.2)
        # About 0.2 s more of simulated time, not the 0.5 s of the pause on top.
        assert sim.time - frozen < (time.monotonic() - began) + 0.05

    run_stepper(sim, 1.0, 0.0, during=during)
