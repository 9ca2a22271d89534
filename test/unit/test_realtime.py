"""dpend_ros.core.realtime: pacing, the loop's thread, lockstep and pause, with no ROS."""

import logging
import math
import threading
import time

from dpend_ros.core import physics
from dpend_ros.core.realtime import Pacer, RealTimeLoop
from dpend_ros.core.simulation import InitialConditions, Simulation
import pytest

PARAMS = physics.Params(m1=1.0, m2=2.0, l1=1.0, l2=0.7)
START = InitialConditions(1.0, -0.5, 0.3, -0.2)
LOSSY = physics.Params(m1=1.0, m2=2.0, l1=1.0, l2=0.7, b1=0.2, b2=0.1, cf1=0.05,
                       cf2=0.05)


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


def run_loop(sim, rtf, seconds, clock=time.monotonic, during=None, setup=None):
    out = Recorder()
    loop = RealTimeLoop(sim, rtf, out.publish, out.log, clock=clock)
    if setup:
        setup(loop)
    crashes = []
    loop.start(on_crash=crashes.append)
    try:
        if during:
            during(loop)
        time.sleep(seconds)
    finally:
        loop.stop()
    assert not crashes
    return loop, out


def test_the_loop_tracks_wall_time():
    sim = Simulation(PARAMS, START)
    began = time.monotonic()
    run_loop(sim, 2.0, 1.0)
    elapsed = time.monotonic() - began
    assert sim.time == pytest.approx(2.0 * elapsed, abs=0.1)


def test_calls_run_on_the_stepping_thread():
    sim = Simulation(PARAMS, START)
    seen = {}

    def during(loop):
        seen['result'] = loop.call(lambda: threading.current_thread().name).result(5)

    run_loop(sim, 1.0, 0.1, during=during)
    assert seen['result'] == 'dpend_loop'


def test_stop_cancels_calls_not_yet_run():
    loop = RealTimeLoop(Simulation(PARAMS, START), 1.0, lambda _s: None, lambda *_a: None)
    future = loop.call(lambda: 'never')
    loop.stop()
    assert future.cancelled()


def test_a_stall_is_reported_and_not_caught_up_in_a_burst():
    offset = [0.0]
    sim = Simulation(PARAMS, START)

    def during(_loop):
        time.sleep(0.2)
        offset[0] = 3.0  # the machine "stalls" for 3 s

    loop, out = run_loop(sim, 1.0, 0.3, clock=lambda: time.monotonic() + offset[0],
                         during=during)
    warnings = [text for level, text in out.logs if level == logging.WARNING]
    assert warnings and 'cannot keep up' in warnings[0]
    assert sim.time < 1.0, 'the backlog was dropped'


def test_non_convergence_pauses_until_a_call():
    sim = Simulation(PARAMS, InitialConditions(2.0, 2.5, 5.0, -5.0), dt=0.1,
                     publish_rate=10.0, integrator='gl4')
    sim.retime(0.1, 10.0)
    frozen = {}

    def during(loop):
        time.sleep(0.5)
        frozen['t'] = loop.call(lambda: sim.time).result(5)
        time.sleep(0.2)
        frozen['later'] = loop.call(lambda: sim.time).result(5)

    # dt is fine at start-up for physics.check_dt but far too large for gl4's iteration.
    sim._step = physics.make_gl4_step(PARAMS, 2.0)
    _, out = run_loop(sim, 1.0, 0.0, during=during)
    errors = [text for level, text in out.logs if level == logging.ERROR]
    assert errors and 'gl4 did not converge' in errors[0] and 'paused' in errors[0]
    assert frozen['t'] == frozen['later'] == 0.0


def wait_for(predicate, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, 'timed out'
        time.sleep(0.001)


def test_lockstep_releases_one_period_per_command_and_holds_it_exactly():
    sim = Simulation(LOSSY, START, command_timeout=0.05)
    taus = [(1.0, -0.5), (0.0, 2.0), (-3.0, 0.0)]

    def during(loop):
        time.sleep(0.3)
        assert sim.time == 0.0, 'no command, no step'
        for tau in taus:
            loop.call(lambda tau=tau: loop.effort(tau)).result(5)
        wait_for(lambda: sim.time >= 0.03 - 1e-12)
        time.sleep(0.2)

    _, out = run_loop(sim, 0.0, 0.0, during=during,
                      setup=lambda loop: loop.set_lockstep(True, 0.05))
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

    def during(loop):
        time.sleep(0.105)
        times['on'] = loop.call(lambda: (loop.set_lockstep(True), sim.time)[1]).result(5)
        time.sleep(0.3)
        times['held'] = loop.call(lambda: sim.time).result(5)
        loop.call(lambda: loop.set_lockstep(False)).result(5)
        time.sleep(0.2)
        times['off'] = loop.call(lambda: sim.time).result(5)

    _, out = run_loop(sim, 1.0, 0.0, during=during)
    # On: the period under way finishes, then the sim waits at that sample.
    assert times['held'] == pytest.approx(math.ceil(times['on'] * 100 - 1e-9) / 100)
    assert times['off'] > times['held'] + 0.1
    stamps = [s.t for s in out.samples]
    assert all(round(b - a, 9) == 0.01 for a, b in zip(stamps, stamps[1:])), 'no jump'


def test_paused_holds_lockstep_and_resumes_without_catching_up():
    sim = Simulation(PARAMS, START)

    def during(loop):
        loop.call(lambda: loop.set_paused(True)).result(5)
        for tau in ((0.5, 0.0), (0.0, 0.5)):
            loop.call(lambda tau=tau: loop.effort(tau)).result(5)
        time.sleep(0.3)
        assert sim.time == 0.0, 'a paused sim used a queued command'
        assert loop.paused
        loop.call(lambda: loop.set_paused(False)).result(5)
        wait_for(lambda: sim.time >= 0.02 - 1e-12)
        time.sleep(0.1)

    _, out = run_loop(sim, 0.0, 0.0, during=during,
                      setup=lambda loop: loop.set_lockstep(True, 5.0))
    # Each queued command released its one period once resumed, and no more.
    assert [round(s.t, 9) for s in out.samples] == [0.0, 0.01, 0.02]


def test_paused_at_real_time_does_not_catch_up_the_pause():
    sim = Simulation(PARAMS, START)

    def during(loop):
        wait_for(lambda: sim.time >= 0.1)
        loop.call(lambda: loop.set_paused(True)).result(5)
        frozen = sim.time
        time.sleep(0.5)
        assert sim.time == frozen
        began = time.monotonic()
        loop.call(lambda: loop.set_paused(False)).result(5)
        time.sleep(0.2)
        # About 0.2 s more of simulated time, not the 0.5 s of the pause on top.
        assert sim.time - frozen < (time.monotonic() - began) + 0.05

    run_loop(sim, 1.0, 0.0, during=during)
