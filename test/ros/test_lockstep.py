"""Lockstep over DDS: one command, one period; served while waiting; switched at runtime."""

import signal
import time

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
