"""core.simulation.realtime: pacing, the loop's thread, lockstep and pause, with no ROS."""

import logging
import math
import threading
import time

from dpend_ros.core.model import physics
from dpend_ros.core.simulation.config import DEFAULT_VALUES, SimConfig
from dpend_ros.core.simulation.realtime import LOCKSTEP_QUEUE, Pacer, RealTimeLoop
from dpend_ros.core.simulation.simulation import InitialConditions, Simulation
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
        self.walls = []
        self.logs = []

    def publish(self, sample):
        self.samples.append(sample)
        self.walls.append(time.monotonic())

    def log(self, level, text):
        self.logs.append((level, text))


def run_loop(sim, rtf, seconds, clock=time.monotonic, during=None, setup=None, out=None,
             on_health=None):
    out = Recorder() if out is None else out
    loop = RealTimeLoop(sim, rtf, out.publish, out.log, clock=clock)
    if setup:
        setup(loop)
    crashes = []
    loop.start(on_crash=crashes.append, on_health=on_health)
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
    _, out = run_loop(sim, 2.0, 1.0)
    # The samples' own publishing times, not the start and stop around them.
    t, wall = [s.t for s in out.samples], out.walls
    assert (t[-1] - t[1]) / (wall[-1] - wall[1]) == pytest.approx(2.0, rel=0.05)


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


def errors_in(out):
    return [text for level, text in out.logs if level == logging.ERROR]


def test_non_convergence_stalls_until_a_parameter_changes():
    sim = Simulation(PARAMS, InitialConditions(2.0, 2.5, 5.0, -5.0), dt=0.1,
                     publish_rate=10.0, integrator='gl4')
    config = SimConfig.from_values(dict(
        DEFAULT_VALUES, m1=1.0, m2=2.0, l1=1.0, l2=0.7, initial_phi1=2.0, initial_phi2=2.5,
        initial_omega1=5.0, initial_omega2=-5.0, integrator='gl4', dt=1e-3))
    seen = {}

    def during(loop):
        wait_for(lambda: errors_in(out), timeout=5.0)
        seen['t'] = loop.call(lambda: sim.time).result(5)
        # Calls that change nothing (a read, a command) do not make it try again: a
        # stalled loop logs its error once, not once a period.
        for _ in range(20):
            loop.call(lambda: loop.effort((0.0, 0.0))).result(5)
        seen['later'] = loop.call(lambda: sim.time).result(5)
        seen['errors'] = len(errors_in(out))
        loop.call(lambda: loop.configure(config, {'dt'})).result(5)
        wait_for(lambda: loop.call(lambda: sim.time).result(5) > 0.05, timeout=5.0)

    # dt is fine at start-up for physics.check_dt but far too large for gl4's iteration.
    sim._step = physics.make_gl4_step(PARAMS, 2.0)
    out = Recorder()
    run_loop(sim, 1.0, 0.0, during=during, out=out)
    errors = errors_in(out)
    assert 'gl4 did not converge' in errors[0] and 'paused' in errors[0]
    assert seen['t'] == seen['later'] == 0.0 and seen['errors'] == 1
    assert len(errors) == 1, 'the new dt cured it'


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
        wait_for(lambda: loop.call(lambda: sim.time).result(5) > times['held'] + 0.1)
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
        # It resumes, at real time: 0.2 s more of simulated time takes about 0.2 s of
        # wall time; a catch-up of the 0.5 s pause would have got there at once.
        wait_for(lambda: sim.time >= frozen + 0.2)
        assert time.monotonic() - began >= 0.2 - 0.02

    run_loop(sim, 1.0, 0.0, during=during)


def test_a_blow_up_stalls_the_loop_and_publishes_nothing_unsound():
    sim = Simulation(physics.Params(), InitialConditions(2.0, 2.5, 1000.0, 0.0), dt=0.1,
                     publish_rate=10.0)
    out = Recorder()

    def during(loop):
        wait_for(lambda: errors_in(out), timeout=5.0)

    run_loop(sim, 1.0, 0.0, during=during, out=out)
    assert [s.t for s in out.samples] == [0.0], 'sample 0 only: no later state was sound'
    assert all(math.isfinite(v) for v in out.samples[0].state)
    assert 'energy balance is lost' in errors_in(out)[0]
    assert 'smaller dt' in errors_in(out)[0] and 'or a reset' in errors_in(out)[0]


def test_a_reset_recovers_a_blown_up_loop():
    sim = Simulation(physics.Params(), InitialConditions(2.0, 2.5, 20.0, 0.0), dt=0.1,
                     publish_rate=10.0)
    out = Recorder()

    def during(loop):
        wait_for(lambda: errors_in(out), timeout=5.0)
        sim.set_initial(InitialConditions(2.0, 2.5, 0.0, 0.0))
        loop.call(loop.reset).result(5)
        wait_for(lambda: out.samples[-1].t > 1.0, timeout=10.0)

    run_loop(sim, 5.0, 0.0, during=during, out=out)
    assert len(errors_in(out)) == 1
    assert all(all(map(math.isfinite, s.state)) for s in out.samples)


def test_a_coarse_step_is_warned_about_before_it_blows_up():
    # 30 rad/s at dt = 0.01 s: a rod turns 0.3 rad a step.
    sim = Simulation(physics.Params(), InitialConditions(0.0, 0.0, 30.0, 30.0), dt=0.01)
    out = Recorder()
    run_loop(sim, 1.0, 0.0, out=out, during=lambda loop: wait_for(
        lambda: any('large for this motion' in t for _l, t in out.logs), timeout=5.0))
    warning = next(t for level, t in out.logs if 'large for this motion' in t)
    assert 'dt = 0.01 s' in warning and 'smaller dt' in warning


def test_the_lockstep_queue_is_bounded_and_cleared_by_a_reset_and_a_toggle():
    sim = Simulation(PARAMS, START)
    out = Recorder()
    seen = {}

    def during(loop):
        loop.call(lambda: loop.set_paused(True)).result(5)  # nothing is used meanwhile
        for tau in range(10):
            loop.call(lambda tau=tau: loop.effort((float(tau), 0.0))).result(5)
        seen['full'] = loop.call(loop.queued).result(5)
        loop.call(loop.reset).result(5)
        seen['after reset'] = loop.call(loop.queued).result(5)
        for _ in range(3):
            loop.call(lambda: loop.effort((1.0, 0.0))).result(5)
        loop.call(lambda: loop.set_lockstep(False)).result(5)
        seen['after toggle'] = loop.call(loop.queued).result(5)

    run_loop(sim, 0.0, 0.0, during=during, out=out,
             setup=lambda loop: loop.set_lockstep(True, 5.0))
    assert seen == {'full': LOCKSTEP_QUEUE, 'after reset': 0, 'after toggle': 0}
    warnings = [t for level, t in out.logs if level == logging.WARNING]
    assert sum('more than one node publishes on effort_commands' in t
               for t in warnings) == 1, 'warned once'


@pytest.mark.full
def test_health_is_reported_every_second_with_its_level():
    sim = Simulation(PARAMS, START)
    reports = []

    def during(loop):
        # A report of a whole second running; on a loaded machine one may say it lagged.
        wait_for(lambda: any(r.level == 'OK' for r in reports[1:]), timeout=30.0)
        loop.call(lambda: loop.set_lockstep(True, 0.1)).result(5)
        wait_for(lambda: reports[-1].level == 'WARN', timeout=5.0)

    run_loop(sim, 1.0, 0.0, during=during, on_health=reports.append)
    first = next(r for r in reports[1:] if r.level == 'OK')
    assert first.message == 'running'
    assert first.real_time_factor == pytest.approx(1.0, abs=0.2)
    mean, p50, p99, most = first.jitter_us
    assert 0.0 <= p50 <= p99 <= most and mean <= most
    assert reports[-1].message.startswith('lockstep: waiting')
    assert reports[-1].lockstep_waits >= 1


def test_a_call_after_stop_is_cancelled_at_once():
    loop = RealTimeLoop(Simulation(PARAMS, START), 1.0, lambda _s: None, lambda *_a: None)
    loop.start(on_crash=lambda _e: None)
    loop.stop()
    future = loop.call(lambda: 'never')
    assert future.cancelled()


def lockstep_samples(taus, inline):
    """Run lockstep with one command per sample, inline or handed over; return samples."""
    sim = Simulation(LOSSY, START)

    def during(loop):
        for k, tau in enumerate(taus):
            wait_for(lambda: len(out.samples) == k + 1)
            if inline:
                # Not taken while the loop's thread holds the state: try again, as
                # the node would hand it over instead.
                while loop.effort_inline(tau) is None:
                    time.sleep(0.0005)
                assert len(out.samples) == k + 2, 'stepped and published on this thread'
            else:
                loop.call(lambda tau=tau: loop.effort(tau))
        wait_for(lambda: len(out.samples) == len(taus) + 1)

    out = Recorder()
    run_loop(sim, 0.0, 0.0, during=during, out=out,
             setup=lambda loop: loop.set_lockstep(True, 5.0))
    return out.samples


def test_an_inline_lockstep_period_is_the_handed_over_one_bit_for_bit():
    taus = [(math.sin(k), math.cos(3 * k)) for k in range(40)]
    inline, handed = lockstep_samples(taus, True), lockstep_samples(taus, False)
    assert [(s.t, s.state, s.work, s.tau) for s in inline] == [
        (s.t, s.state, s.work, s.tau) for s in handed]


def test_the_inline_path_declines_what_the_loop_must_order_or_pace():
    sim = Simulation(LOSSY, START)

    def during(loop):
        wait_for(lambda: len(out.samples) == 1)
        loop.call(lambda: loop.set_paused(True)).result(5)
        assert loop.effort_inline((1.0, 0.0)) is None, 'paused'
        loop.call(lambda: loop.set_paused(False)).result(5)
        loop.call(lambda: loop.set_real_time_factor(1e-3)).result(5)
        assert loop.effort_inline((1.0, 0.0)) is None, 'the period is not due yet'
        loop.call(lambda: loop.set_real_time_factor(0.0)).result(5)
        loop.call(lambda: loop.set_lockstep(False)).result(5)
        assert loop.effort_inline((1.0, 0.0)) is None, 'not in lockstep'

    out = Recorder()
    run_loop(sim, 0.0, 0.0, during=during, out=out,
             setup=lambda loop: loop.set_lockstep(True, 5.0))
    assert all(s.tau == (0.0, 0.0) for s in out.samples), 'no declined command was taken'
