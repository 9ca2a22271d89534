"""Lockstep over DDS: one command, one period; served while waiting; switched at runtime."""

import signal
import time

import pytest
from sim_helpers import phase_rows, set_parameters, sim_args, wait_until
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from test_effort import Commander, last_row


def test_each_command_releases_one_period_and_waiting_stays_responsive(ros, launch,
                                                                       namespace):
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    sim = launch('sim', *sim_args(namespace, lockstep=True, lockstep_timeout=0.2))
    sim.wait_for_output('lockstep: waiting for effort_commands at t = 0.000 s')
    # While it waits: a parameter set and a reset are answered, and time stands still.
    result, = set_parameters(ros, f'{namespace}/dpend_sim', m2=2)
    assert result.successful
    assert ros.call(Trigger, f'{namespace}/reset', Trigger.Request()).success
    wait_until(lambda: phases.messages and last_row(phases)['episode'] == 1.0)
    assert last_row(phases)['t'] == 0.0
    commander = Commander(ros, namespace)
    for k in range(1, 4):
        commander.send(0.5 * k, 0.0)
        wait_until(lambda k=k: abs(last_row(phases)['t'] - 0.01 * k) < 1e-9,
                   what=f'period {k}')
    time.sleep(0.5)  # no further command: no further period
    rows = phase_rows(phases.snapshot())
    assert [round(r['t'], 9) for r in rows if r['episode'] == 1.0] == [0.0, 0.01, 0.02, 0.03]
    # In lockstep a sample shows the command that drove the period before it.
    assert [r['tau1'] for r in rows if r['episode'] == 1.0] == [0.0, 0.5, 1.0, 1.5]
    began = time.monotonic()
    assert sim.stop(signal.SIGTERM) == 0
    assert time.monotonic() - began < 5.0, 'SIGTERM ends a waiting sim at once'
    assert 'Traceback' not in sim.output()
    commander.close()


def test_lockstep_switched_at_runtime_keeps_time_continuous(ros, launch, namespace):
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    launch('sim', *sim_args(namespace))
    phases.wait_for(20)
    node = f'{namespace}/dpend_sim'
    assert set_parameters(ros, node, lockstep=True)[0].successful
    # It applies on the stepping thread and finishes the period under way: wait for the
    # stream to stop, then check that it stays stopped.

    def settled():
        before = len(phases.messages)
        time.sleep(0.2)
        return len(phases.messages) == before
    wait_until(settled, what='the stream to stop')
    held = last_row(phases)['t']
    time.sleep(0.5)
    assert last_row(phases)['t'] == held, 'waiting in lockstep'
    assert set_parameters(ros, node, lockstep=False)[0].successful
    wait_until(lambda: last_row(phases)['t'] > held + 0.5, what='running again')
    stamps = [r['t'] for r in phase_rows(phases.snapshot())]
    assert all(abs(b - a - 0.01) < 1e-9 for a, b in zip(stamps, stamps[1:])), 'no jump'
    for values, reason in (({'lockstep_timeout': 0.0}, 'lockstep_timeout'),
                           ({'lockstep': 'yes'}, 'Wrong parameter type')):
        result, = set_parameters(ros, node, **values)
        assert not result.successful and reason in result.reason, result.reason


def diagnostic(health, namespace, key):
    """Return the value of ``key`` in the sim's newest /diagnostics status, or None."""
    for msg in reversed(health.snapshot()):
        for status in msg.status:
            if status.name == f'{namespace}/dpend_sim: simulation':
                return next(kv.value for kv in status.values if kv.key == key)
    return None


def test_a_second_publisher_cannot_delay_the_loop_for_good(ros, launch, namespace):
    """The queue holds 4 commands, says once that two nodes publish, and a reset empties it."""
    from diagnostic_msgs.msg import DiagnosticArray
    health = ros.subscribe(DiagnosticArray, '/diagnostics')
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    sim = launch('sim', *sim_args(namespace, lockstep=True, lockstep_timeout=100.0,
                                  paused=True, real_time_factor=0.0))
    node = f'{namespace}/dpend_sim'
    commander = Commander(ros, namespace)
    for k in range(10):  # commands from two nodes would pile up like this
        commander.send(0.1 * k, 0.0)
    wait_until(lambda: diagnostic(health, namespace,
                                  'lockstep commands dropped from a full queue') == '6',
               what='6 of 10 commands dropped')
    assert diagnostic(health, namespace, 'lockstep commands queued') == '4'
    assert set_parameters(ros, node, paused=False)[0].successful
    wait_until(lambda: phases.messages and abs(last_row(phases)['t'] - 0.04) < 1e-9,
               what='the 4 queued periods')
    time.sleep(0.5)  # and no fifth: the dropped commands release nothing
    assert abs(last_row(phases)['t'] - 0.04) < 1e-9
    # The oldest were dropped: each sample shows the command that drove its period.
    assert [r['tau1'] for r in phase_rows(phases.snapshot())][-4:] == pytest.approx(
        [0.6, 0.7, 0.8, 0.9])
    assert sim.output().count('more than one node publishes on effort_commands') == 1

    # Commands queued for one episode answer none of the next: a reset empties the queue.
    assert set_parameters(ros, node, paused=True)[0].successful
    for k in range(3):
        commander.send(1.0, 0.0)
    wait_until(lambda: diagnostic(health, namespace, 'lockstep commands queued') == '3',
               what='3 commands queued')
    assert ros.call(Trigger, f'{namespace}/reset', Trigger.Request()).success
    wait_until(lambda: diagnostic(health, namespace, 'lockstep commands queued') == '0',
               what='an empty queue after the reset')
    assert set_parameters(ros, node, paused=False)[0].successful
    wait_until(lambda: last_row(phases)['episode'] == 1.0, what='the reset sample')
    time.sleep(0.5)  # no stale command drives the new episode
    assert last_row(phases)['episode'] == 1.0 and last_row(phases)['t'] == 0.04
    commander.close()
