"""The installed `sim` executable, driven over DDS as ros2 run / param / service do."""

import math
import re
import signal
import time

from dpend_ros.core.model import physics, plant
from dpend_ros.core.simulation.simulation import InitialConditions, Simulation
from dpend_ros.ros.topics import phase_state
import pytest
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from sim_helpers import (
    check_consecutive, check_row_consistent, describe, DOUBLE, find_change,
    get_parameter_values,
    get_parameters, phase_rows, row_params, row_state, set_parameters,
    set_parameters_atomically, sim_args, wait_until)
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger
from test_recorder import read_csv, wait_for_rows

UNEQUAL = {'m1': 1.0, 'm2': 2.0, 'l1': 1.0, 'l2': 0.7}
START = {'initial_phi1': 1.0, 'initial_phi2': -0.5,
         'initial_omega1': 0.3, 'initial_omega2': -0.2}


def start_sim(launch, namespace, **params):
    return launch('sim', *sim_args(namespace, **params))


def watch_sim(ros, launch, namespace, count, **params):
    """Start sim and wait for ``count`` phase_state samples; return its node name and them."""
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    start_sim(launch, namespace, **params)
    phases.wait_for(count)
    return f'{namespace}/dpend_sim', phases


def subscribe_all(ros, namespace):
    return (ros.subscribe(JointState, f'{namespace}/joint_states'),
            ros.subscribe(Float64, f'{namespace}/hamiltonian'),
            ros.subscribe(Float64MultiArray, f'{namespace}/phase_state'))


def stamp_seconds(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_joint_states_and_hamiltonian_match_physics(ros, launch, namespace):
    joints, energies, phases = subscribe_all(ros, namespace)
    start_sim(launch, namespace, joint_names=['shoulder', 'elbow'], frame_id='base',
              **UNEQUAL, **START)
    msgs = joints.wait_for(150)
    energy = [m.data for m in energies.wait_for(150)]

    params = physics.Params(**UNEQUAL)
    state = physics.state_from_omega(1.0, -0.5, 0.3, -0.2, params)
    expected = {0: state}
    step = physics.make_rk4_step(params, 1e-3)
    last = round(stamp_seconds(msgs[-1]) / 1e-3)
    for n in range(1, last + 1):
        state = step(state)
        expected[n] = state
    for msg in msgs:
        assert list(msg.name) == ['shoulder', 'elbow']
        assert msg.header.frame_id == 'base'
        n = round(stamp_seconds(msg) / 1e-3)
        assert n % 10 == 0, 'publish_rate 100 Hz at dt 1 ms samples every 10 steps'
        want = expected[n]
        omega = physics.momentum_to_omega(want, params)
        assert max(abs(a - b) for a, b in zip(msg.position, want[:2])) <= 1e-9
        assert max(abs(a - b) for a, b in zip(msg.velocity, omega)) <= 1e-9
    stamps = [round(stamp_seconds(m) / 1e-3) for m in msgs]
    assert stamps == list(range(stamps[0], stamps[0] + 10 * len(stamps), 10)), 'no gaps'

    # The hamiltonian messages are H of consecutive samples, in order: each is exactly
    # (==) the H that phase_state carries for its sample, matched from the first one.
    rows = phase_rows(phases.wait_for(200))
    hs = [row['H'] for row in rows]
    assert hs.count(energy[0]) == 1, "the first hamiltonian is one sample's H exactly"
    first = hs.index(energy[0])
    assert energy[:100] == hs[first:first + 100]
    for row in rows[first:first + 100]:
        n = round(row['t'] / 1e-3)
        if n in expected:
            assert abs(row['H'] - physics.hamiltonian(expected[n], params)) <= 1e-9

    # phase_state carries the whole state of the same step, with its parameters.
    for a, b in zip(rows, rows[1:]):
        check_row_consistent(b)
        check_consecutive(a, b, 1e-3)
        assert b['sample'] == a['sample'] + 1


def test_positions_are_absolute_and_not_wrapped(ros, launch, namespace):
    joints = ros.subscribe(JointState, f'{namespace}/joint_states')
    start_sim(launch, namespace, initial_phi1=0.0, initial_phi2=0.0, initial_omega1=0.0,
              initial_omega2=12.0, publish_rate=1000.0)
    wait_until(lambda: max(m.position[1] for m in joints.wait_for(1)) > math.pi + 0.5,
               what='a spinning rod to keep counting past pi')


def test_parameter_sets_as_ros2_param_does(ros, launch, namespace):
    node, phases = watch_sim(ros, launch, namespace, 5, **UNEQUAL, **START)

    # `ros2 param set /dpend_sim m2 2` sends an integer.
    result, = set_parameters(ros, node, m2=3)
    assert result.successful, result.reason
    assert get_parameters(ros, node, 'm2')['m2'].type == DOUBLE
    assert get_parameter_values(ros, node, 'm2') == {'m2': 3.0}

    rejected = [
        ({'m1': -1.0}, 'm1'), ({'m1': 0.0}, 'm1 must be a finite number > 0'),
        ({'l2': 0}, 'l2 must be a finite number > 0'), ({'g': -1.0}, 'g'),
        ({'m2': math.nan}, 'm2'), ({'l1': math.inf}, 'l1'),
        ({'dt': 0.0}, 'dt'), ({'dt': -1e-3}, 'dt'),
        ({'publish_rate': 5000.0}, '1/dt = 1000.0 Hz'),
        ({'real_time_factor': -1.0}, 'real_time_factor'),
        ({'integrator': 'euler'}, 'integrator must be one of gl4, rk4'),
        ({'m1': 'heavy'}, 'Wrong parameter type'),
        ({'initial_phi1': math.nan}, 'initial_phi1'),
        ({'joint_names': ['only_one']}, 'joint_names'),
        ({'friction_shape': 'coulomb'}, 'friction_shape must be one of tanh, atan'),
        ({'r2': -0.1}, 'r2 out of range'),
        ({'I2': 0.5}, 'is not positive definite at every angle'),
        ({'plant_file': 'design_C.1/model_1.0'}, 'read-only'),
    ]
    for values, reason in rejected:
        result, = set_parameters(ros, node, **values)
        assert not result.successful, values
        assert reason in result.reason, (values, result.reason)
    names = ('m1', 'm2', 'l1', 'l2', 'g', 'dt', 'publish_rate', 'integrator')
    assert get_parameter_values(ros, node, *names) == {
        'm1': 1.0, 'm2': 3.0, 'l1': 1.0, 'l2': 0.7, 'g': physics.DEFAULT_G, 'dt': 1e-3,
        'publish_rate': 100.0, 'integrator': 'rk4'}
    # The simulation went on under the accepted parameters.
    before = len(phases.messages)
    rows = phase_rows(phases.wait_for(before + 20))[-20:]
    assert all(r['m2'] == 3.0 for r in rows)
    for a, b in zip(rows, rows[1:]):
        check_consecutive(a, b, 1e-3)

    descriptors = describe(ros, node, 'm1', 'dt', 'initial_phi1', 'real_time_factor')
    assert 'kg' in descriptors['m1'].description
    assert descriptors['m1'].floating_point_range[0].from_value == 0.0
    assert ', s' in descriptors['dt'].description
    assert 'rad' in descriptors['initial_phi1'].description
    assert descriptors['dt'].type == DOUBLE


def test_mass_change_keeps_angles_and_velocities_continuous(ros, launch, namespace):
    node, phases = watch_sim(ros, launch, namespace, 20, **UNEQUAL, **START)
    result = set_parameters_atomically(ros, node, m2=0.5, l2=1.3)
    assert result.successful
    wait_until(lambda: phase_rows(phases.snapshot()[-1:])[0]['m2'] == 0.5)
    rows = phase_rows(phases.wait_for(len(phases.messages) + 50))
    index = next(i for i, r in enumerate(rows) if r['m2'] == 0.5)
    before, after = rows[index - 1], rows[index]
    assert row_params(after) == physics.Params(1.0, 0.5, 1.0, 1.3)
    find_change(before, after, row_params(before), row_params(after), 1e-3)
    for a, b in zip(rows[index:], rows[index + 1:]):
        check_row_consistent(b)
        check_consecutive(a, b, 1e-3)


def test_reset_restores_initial_state_and_time_goes_on(ros, launch, namespace):
    node, phases = watch_sim(ros, launch, namespace, 30, **UNEQUAL, **START)
    result = set_parameters_atomically(ros, node, initial_phi1=0.25, initial_omega2=1.5)
    assert result.successful
    # initial_* wait for the reset.
    rows = phase_rows(phases.wait_for(len(phases.messages) + 5))
    assert rows[-1]['episode'] == 0.0
    response = ros.call(Trigger, f'{namespace}/reset', Trigger.Request())
    assert response.success
    assert 'phi1=0.25 rad' in response.message and 'omega2=1.5 rad/s' in response.message
    wait_until(lambda: phase_rows(phases.snapshot()[-1:])[0]['episode'] == 1.0)
    rows = phase_rows(phases.wait_for(len(phases.messages) + 20))
    index = next(i for i, r in enumerate(rows) if r['episode'] == 1.0)
    first = rows[index]
    params = physics.Params(**UNEQUAL)
    assert row_state(first) == physics.state_from_omega(0.25, -0.5, 0.3, 1.5, params)
    assert first['t'] >= rows[index - 1]['t'], 'simulated time never runs backwards'
    assert f't={first["t"]!r} s' in response.message
    # It names the episode it began (the benchmark's lanes wait for that one).
    assert '(episode 1)' in response.message
    for a, b in zip(rows[index:], rows[index + 1:]):
        assert b['t'] > a['t']
        check_consecutive(a, b, 1e-3)


def test_clock_is_simulated_time(ros, launch, namespace):
    clocks = ros.subscribe(Clock, '/clock')
    joints = ros.subscribe(JointState, f'{namespace}/joint_states')
    start_sim(launch, namespace)
    joints.wait_for(50)
    ticks = [c.clock.sec + c.clock.nanosec * 1e-9 for c in clocks.wait_for(50)]
    assert all(b > a for a, b in zip(ticks, ticks[1:]))
    stamps = {round(stamp_seconds(m), 6) for m in joints.snapshot()}
    later = [round(t, 6) for t in ticks if t >= min(stamps) and t <= max(stamps)]
    assert later and set(later) <= stamps


def test_no_clock_when_switched_off(ros, launch, namespace):
    clocks = ros.subscribe(Clock, '/clock')
    joints = ros.subscribe(JointState, f'{namespace}/joint_states')
    start_sim(launch, namespace, publish_clock=False)
    joints.wait_for(100)
    assert clocks.snapshot() == []


def test_real_time_factor_within_two_percent(ros, launch, namespace):
    joints = ros.subscribe(JointState, f'{namespace}/joint_states')
    sim = start_sim(launch, namespace)
    joints.wait_for(100)
    time.sleep(10.0)
    msgs = joints.snapshot()
    sent = joints.sent[:len(msgs)]
    first, last = 100, len(msgs) - 1
    out = sim
    sim = stamp_seconds(msgs[last]) - stamp_seconds(msgs[first])
    wall = sent[last] - sent[first]
    status = re.findall(r'sim time [0-9.]+ s, real-time factor [0-9.]+, H - H0 - W = \S+ J, '
                        r'input power \S+ W', out.output())
    assert len(status) >= 2, 'a status line every 5 s'
    assert wall > 9.0, out.output()
    assert abs(sim / wall - 1.0) < 0.02, f'real-time factor {sim / wall}: {out.output()}'


def test_timing_parameters_retime_without_a_restart(ros, launch, namespace):
    node, phases = watch_sim(ros, launch, namespace, 10, **UNEQUAL, **START)
    result = set_parameters_atomically(ros, node, dt=0.002, publish_rate=25.0)
    assert result.successful, result.reason
    wait_until(lambda: _spaced(phases, 0.04), what='samples 40 ms apart')
    rows = phase_rows(phases.wait_for(len(phases.messages) + 10))
    tail = rows[-10:]
    for a, b in zip(tail, tail[1:]):
        assert round((b['t'] - a['t']) / 0.002) == 20
        check_consecutive(a, b, 0.002)
    # real_time_factor 3 triples the pace of simulated time (a loose bound, not a benchmark).
    result, = set_parameters(ros, node, real_time_factor=3)
    assert result.successful
    time.sleep(0.5)
    first = len(phases.messages)
    time.sleep(3.0)
    msgs = phases.snapshot()[first:]
    sent = phases.sent[first:first + len(msgs)]
    sim_span = phase_rows(msgs[-1:])[0]['t'] - phase_rows(msgs[:1])[0]['t']
    assert sim_span / (sent[len(msgs) - 1] - sent[0]) == pytest.approx(3.0, rel=0.1)


def _spaced(collector, spacing):
    rows = phase_rows(collector.snapshot()[-2:])
    return len(rows) == 2 and abs(rows[1]['t'] - rows[0]['t'] - spacing) < 1e-9


def test_as_fast_as_possible_stays_responsive(ros, launch, namespace):
    node, phases = watch_sim(ros, launch, namespace, 10, real_time_factor=0.0)
    began = time.monotonic()
    result, = set_parameters(ros, node, m1=2)
    assert result.successful
    response = ros.call(Trigger, f'{namespace}/reset', Trigger.Request())
    assert response.success
    # Loose: answered while the loop runs flat out (about 0.1 s here alone, 5 s beside
    # two CPU-bound processes); a loop that starved the executor would not answer at all.
    assert time.monotonic() - began < 15.0
    wait_until(lambda: phase_rows(phases.snapshot()[-1:])[0]['episode'] == 1.0)
    rows = phase_rows(phases.snapshot())
    sent = phases.sent[:len(rows)]
    last = max(i for i, row in enumerate(rows) if row['episode'] == 0.0)
    # Loose: simulated seconds per wall second, by the sim's own send times (20 or more
    # here alone, 4 beside CPU-bound processes); bench_sim measures it.
    factor = (rows[last]['t'] - rows[0]['t']) / (sent[last] - sent[0])
    assert factor > 1.5, f'{factor:.2f} simulated s per wall s: not faster than real time'


def test_two_runs_publish_identical_samples(ros, launch):
    collectors = []
    for run in range(2):
        namespace = f'/determinism{run}'
        collectors.append(ros.subscribe(Float64MultiArray, f'{namespace}/phase_state'))
        start_sim(launch, namespace, integrator='gl4', **UNEQUAL, **START)
        collectors[-1].wait_for(100)
    first_of_run0 = phase_rows(collectors[0].snapshot()[:1])[0]['t']
    wait_until(lambda: phase_rows(collectors[1].snapshot()[-1:])[0]['t'] > first_of_run0 + 1)
    runs = [{r['t']: r for r in phase_rows(c.snapshot())} for c in collectors]
    common = sorted(set(runs[0]) & set(runs[1]))
    assert len(common) > 20
    for t in common:
        a, b = runs[0][t], runs[1][t]
        assert {k: a[k] for k in a if k != 'sample'} == {k: b[k] for k in b if k != 'sample'}


def test_joint_states_carry_the_sensors_reading_and_phase_state_both(ros, launch, namespace):
    """Noise and delay on joint_states; phase_state keeps the truth and the reading."""
    sensor = {'measurement_noise': [0.0, 0.01, 0.0, 0.2], 'measurement_delay': 0.02,
              'noise_seed': 7}
    runs = []
    for run in range(2):
        ns = f'{namespace}_{run}'
        joints = ros.subscribe(JointState, f'{ns}/joint_states')
        # Transient local, as the recorder reads it: each run from sample 0, however late
        # the match, so that the two runs' samples line up.
        phases = ros.subscribe(Float64MultiArray, f'{ns}/phase_state', qos=phase_state.qos())
        start_sim(launch, ns, **UNEQUAL, **START, **sensor)
        phases.wait_for(150)
        joints.wait_for(20)  # the volatile reader of joint_states may match later
        received = joints.snapshot()
        # The history reader may still be catching up on a busy machine: its rows are read
        # once they reach the newest joint_states taken here.
        newest = max(stamp_seconds(msg) for msg in received)
        wait_until(lambda: phase_rows(phases.snapshot()[-1:])[0]['t'] >= newest)
        runs.append({r['t']: r for r in phase_rows(phases.snapshot())})
        rows = runs[-1]
        matched = 0
        for msg in received:
            row = rows.get(stamp_seconds(msg))
            if row is None:
                continue
            matched += 1
            assert tuple(msg.position) == (row['phi1_measured'], row['phi2_measured'])
            assert tuple(msg.velocity) == (row['omega1_measured'], row['omega2_measured'])
        assert matched > 10
    ordered = sorted(runs[0].values(), key=lambda r: r['t'])
    for a, b in zip(ordered[2:], ordered[4:]):
        # Two samples behind (0.02 s at 100 Hz), then noise on the elbow and the rates.
        assert b['phi1_measured'] == a['phi1']
        assert abs(b['phi2_measured'] - a['phi2']) < 0.06
        assert b['omega1_measured'] == a['omega1'] and b['omega2_measured'] != a['omega2']
    common = sorted(set(runs[0]) & set(runs[1]))
    assert len(common) > 20, 'the seeded noise repeats run after run'
    for t in common:
        assert all(runs[0][t][k] == runs[1][t][k] for k in (
            'phi1_measured', 'phi2_measured', 'omega1_measured', 'omega2_measured'))
    result, = set_parameters(ros, f'{namespace}_0/dpend_sim', measurement_noise=[0.0, -1.0])
    assert not result.successful and 'measurement_noise must be four' in result.reason


def test_the_actuator_applies_noise_lag_and_pulses_as_the_core_does(ros, launch, namespace):
    """torque_response, torque_noise and perturbations over DDS, bit for bit the core's."""
    actuator = {'torque_response': 0.5, 'torque_noise': [0.2, 0.1], 'noise_seed': 3,
                'perturbations': [0.3, 0.05, 2.0, 1.0, 0.6, 0.1, -1.0, 0.0]}
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state', qos=phase_state.qos())
    start_sim(launch, namespace, **UNEQUAL, **START, **actuator)
    rows = phase_rows(phases.wait_for(120))
    sim = Simulation(physics.Params(**UNEQUAL), InitialConditions(1.0, -0.5, 0.3, -0.2))
    sim.set_actuator(0.5, (0.2, 0.1), actuator['perturbations'], 3)
    expected = {0: sim.sample()}
    for sample in sim.advance(1.2, 10 ** 6):
        expected[sample.index] = sample
    assert len(rows) >= 100 and rows[0]['sample'] == 0
    for row in rows[:100]:
        want = expected[row['sample']]
        assert row_state(row) == want.state and row['W'] == want.work
        assert (row['tau1_applied'], row['tau2_applied']) == want.applied
        assert (row['tau1'], row['tau2']) == (0.0, 0.0), 'the command in force is none'
    pulse = max(abs(r['tau2_applied']) for r in rows if 0.28 < r['t'] < 0.32)
    assert pulse > 1.5, 'the elbow pulse at 0.3 s is applied'
    node = f'{namespace}/dpend_sim'
    result, = set_parameters(ros, node, perturbations=[1.0, 0.05, 2.0])
    assert not result.successful and 'groups of four numbers' in result.reason
    result, = set_parameters(ros, node, torque_response=2.5)
    assert not result.successful
    result, = set_parameters(ros, node, perturbations=[])
    assert result.successful


def test_a_knock_on_its_topic_drives_both_joints_as_the_core_does(ros, launch, namespace):
    """The knock topic over DDS, timed (q1,q2,t) and at once (phi1,phi2), bit for bit."""
    from dpend_ros.ros.topics import knock
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state', qos=phase_state.qos())
    sim_process = start_sim(launch, namespace, **UNEQUAL, **START, paused='true',
                            knock_length=0.1)
    node = f'{namespace}/dpend_sim'
    publisher = ros.node.create_publisher(Float64MultiArray, f'{namespace}/knock',
                                          knock.qos())
    wait_until(lambda: publisher.get_subscription_count() > 0, what='the knock reader')
    publisher.publish(knock.make_message(2.0, -1.0, 0.3))
    assert publisher.wait_for_all_acked(Duration(seconds=10))
    assert set_parameters(ros, node, paused=False)[0].successful
    rows = phase_rows(phases.wait_for(80))
    sim = Simulation(physics.Params(**UNEQUAL), InitialConditions(1.0, -0.5, 0.3, -0.2))
    sim.knock_length = 0.1
    sim.knock(2.0, -1.0, 0.3)
    expected = {0: sim.sample()}
    for sample in sim.advance(0.8, 10 ** 6):
        expected[sample.index] = sample
    for row in rows[:80]:
        want = expected[row['sample']]
        assert row_state(row) == want.state and row['W'] == want.work
        assert (row['tau1_applied'], row['tau2_applied']) == want.applied
    knocked = [r for r in rows[:80] if r['tau1_applied'] != 0.0]
    assert knocked and 0.3 < knocked[0]['t'] <= 0.32 and knocked[-1]['t'] <= 0.42
    assert all(abs(r['tau2_applied']) <= 6.0 for r in knocked)
    # At once, in absolute angles; and bad ones, named, with the sim going on.
    count = len(phases.snapshot())
    publisher.publish(knock.make_absolute(0.0, 3.0))
    wait_until(lambda: any(r['tau1_applied'] != 0.0
                           for r in phase_rows(phases.snapshot()[count:])),
               what='the knock at once')
    bad = Float64MultiArray(data=[1.0])
    publisher.publish(bad)
    bad.data = [math.nan, 0.0]
    publisher.publish(bad)
    sim_process.wait_for_output('ignoring a knock on')
    sim_process.wait_for_output('must be finite')
    out = sim_process.output()
    assert 'expected 2 values' in out and 'finite' in out and 'Traceback' not in out
    count = len(phases.snapshot())
    phases.wait_for(count + 10)


def test_namespace_moves_every_name(ros, launch):
    joints = ros.subscribe(JointState, '/left/joint_states')
    start_sim(launch, '/left')
    joints.wait_for(5)
    response = ros.call(Trigger, '/left/reset', Trigger.Request())
    assert response.success
    assert 'm1' in get_parameter_values(ros, '/left/dpend_sim', 'm1')


def test_sigint_and_sigterm_exit_cleanly(ros, launch, namespace):
    for sig in (signal.SIGINT, signal.SIGTERM):
        joints = ros.subscribe(JointState, f'{namespace}/{sig.name}/joint_states')
        sim = launch('sim', '--ros-args', '-r', f'__ns:={namespace}/{sig.name}')
        joints.wait_for(5)
        assert sim.stop(sig) == 0
        assert 'Traceback' not in sim.output()


def test_bad_command_line_values_give_one_line(launch, namespace):
    cases = [
        (['-p', 'm1:=-1.0'], 'm1'),
        (['-p', 'l2:=0.0'], 'l2 must be a finite number > 0'),
        (['-p', 'm1:=heavy'], 'm1'),
        (['-p', 'integrator:=euler'], 'integrator must be one of gl4, rk4'),
        (['-p', 'publish_rate:=5000.0'], 'publish_rate'),
        (['-p', 'plant_file:=/nonexistent/model_parameters.yml'],
         'plant_file: cannot read the plant file /nonexistent/model_parameters.yml'),
        (['-p', 'Ir:=-1.0'], 'Ir'),
    ]
    for args, text in cases:
        sim = launch('sim', '--ros-args', '-r', f'__ns:={namespace}', *args)
        assert sim.popen.wait(30) != 0
        out = sim.output()
        assert text in out and 'Traceback' not in out, out
        assert len(out.strip().splitlines()) == 1, out


def test_a_plant_file_sets_the_design_and_overrides_win(ros, launch, namespace, tmp_path):
    """The simulation v2 leaderboards' plant: design C.1 model 1.0 less Ir, b and cf."""
    node, phases = watch_sim(ros, launch, namespace, 20, plant_file='design_C.1/model_1.0',
                             Ir=0.0, b1=0.0, b2=0.0, cf1=0.0, cf2=0.0, **START)
    want = plant.load_params('design_C.1/model_1.0', Ir=0.0, b1=0.0, b2=0.0, cf1=0.0,
                             cf2=0.0)
    names = ('m1', 'm2', 'l1', 'l2', 'r1', 'r2', 'I1', 'I2', 'Ir', 'gr', 'g', 'b1', 'cf2',
             'friction_shape', 'friction_velocity', 'max_effort')
    got = get_parameter_values(ros, node, *names)
    assert got == {**{n: getattr(want, n) for n in names[:-1]}, 'max_effort': [10.0, 10.0]}
    rows = phase_rows(phases.snapshot())[-20:]
    for a, b in zip(rows, rows[1:]):
        assert row_params(b) == want
        check_row_consistent(b)
        check_consecutive(a, b, 1e-3)
    # A file of one's own: what it lacks keeps the sim's defaults.
    path = tmp_path / 'model_parameters.yml'
    path.write_text('m1: 0.5\nm2: 0.6\nl1: 0.2\nl2: 0.3\nr2: 0.25\nI2: 0.05\n')
    other = f'{namespace}_own'
    phases = ros.subscribe(Float64MultiArray, f'{other}/phase_state')
    start_sim(launch, other, plant_file=str(path))
    row = phase_rows(phases.wait_for(3))[-1]
    assert (row['m1'], row['r1'], row['r2'], row['I2'], row['friction_shape']) == (
        0.5, 0.2, 0.25, 0.05, physics.FRICTION_SHAPES.index('atan'))
    assert row['I1'] == 0.5 * 0.2 * 0.2 and row['Ir'] == 0.0


def test_integer_on_the_command_line_is_a_float(ros, launch, namespace):
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    start_sim(launch, namespace, m2=2, l2=1)
    row = phase_rows(phases.wait_for(3))[-1]
    assert (row['m2'], row['l2']) == (2.0, 1.0)


def test_the_loop_logs_info_warnings_and_errors_with_their_severities(ros, launch, namespace):
    """INFO, WARN and ERROR from the loop's thread, each with its own severity."""
    # 30 rad/s at dt = 0.01 s: a rod turns 0.3 rad a step, which is warned about.
    sim = start_sim(launch, namespace, dt=0.01, initial_phi1=0.0, initial_phi2=0.0,
                    initial_omega1=30.0, initial_omega2=30.0)
    sim.wait_for_output('[WARN]')
    node = f'{namespace}/dpend_sim'
    assert all(r.successful for r in set_parameters(ros, node, publish_rate=10.0, dt=0.1,
                                                    initial_omega1=1000.0))
    assert ros.call(Trigger, f'{namespace}/reset', Trigger.Request()).success
    sim.wait_for_output('[ERROR]')
    out = sim.output()
    assert re.search(r'\[INFO\] .*simulating m1=', out)
    assert re.search(r'\[WARN\] .*dt = 0.01 s is large for this motion', out)
    assert re.search(r'\[ERROR\] .*the energy balance is lost.*smaller dt', out)
    assert 'Traceback' not in out and sim.popen.poll() is None


def test_a_blow_up_is_never_published_shows_on_diagnostics_and_is_recovered(
        ros, launch, namespace, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    csv_path = tmp_path / 'run.csv'
    health = ros.subscribe(DiagnosticArray, '/diagnostics')
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    sim = start_sim(launch, namespace, real_time_factor=4.0)
    recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}', '-p',
                      f'output_path:={csv_path}', '-p', 'flush_period:=0.05')
    name = f'{namespace}/dpend_sim: simulation'

    def statuses():
        return [s for m in health.snapshot() for s in m.status if s.name == name]

    def healthy(status):
        # OK, or on a loaded machine a WARN about the timing it could not keep (the health
        # reports what happened: it is not an idle machine's timing to assert).
        return status.level == DiagnosticStatus.OK or (
            status.level == DiagnosticStatus.WARN and re.search(
                'real-time factor|published late|cannot keep up', status.message))

    wait_until(lambda: statuses(), what='/diagnostics from the sim')
    first = statuses()[-1]
    keys = {kv.key for kv in first.values}
    assert healthy(first), first
    assert first.hardware_id
    assert {'achieved real-time factor', 'wake-up jitter p99 (us)',
            'energy balance error H - H0 - W (J)', 'commands clamped to max_effort',
            'lockstep periods that waited for a command'} <= keys

    # The recorder is matched and writing before the blow-up (a start can take 20 s).
    wait_for_rows(csv_path, 1)
    # The case: dt = 0.1 and initial_omega1 = 1000 are each allowed.
    node = f'{namespace}/dpend_sim'
    assert all(r.successful for r in set_parameters(ros, node, publish_rate=10.0, dt=0.1,
                                                    initial_omega1=1000.0))
    assert ros.call(Trigger, f'{namespace}/reset', Trigger.Request()).success
    wait_until(lambda: statuses()[-1].level == DiagnosticStatus.ERROR,
               what='an ERROR on /diagnostics')
    assert 'stopped' in statuses()[-1].message
    held = len(phases.snapshot())
    # A smaller dt and a reset recover it.
    assert all(r.successful for r in set_parameters(ros, node, dt=1e-3, publish_rate=100.0,
                                                    initial_omega1=0.0))
    assert ros.call(Trigger, f'{namespace}/reset', Trigger.Request()).success
    wait_until(lambda: len(phases.snapshot()) > held + 50, what='samples after the cure')
    wait_until(lambda: healthy(statuses()[-1]), what='OK (or a timing WARN) again')
    wait_for_rows(csv_path, 50)
    assert recorder.stop() == 0
    _header, rows = read_csv(csv_path)  # every value finite
    assert len(rows) > 50
    for msg in phases.snapshot():
        assert all(map(math.isfinite, msg.data))
    errors = re.findall(r'\[ERROR\].*', sim.output())
    assert len(errors) == 1 and 'smaller dt' in errors[0]


def test_a_late_subscriber_gets_the_current_joint_state_never_a_stale_one(
        ros, launch, namespace):
    # The issue's case: a subscriber that came and went left joint_states' history behind;
    # a late `ros2 topic echo --once` then printed a state 30 s old.
    latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    early = ros.subscribe(JointState, f'{namespace}/joint_states', qos=latched)
    start_sim(launch, namespace, publish_rate=100.0)
    early.wait_for(5)
    ros.unsubscribe(early)
    # The sim runs on with no joint_states subscriber for a while.
    wait_until(lambda: phase_rows(phases.snapshot()[-1:])[0]['t'] > 2.0,
               what='2 s more of simulated time')
    now = phase_rows(phases.snapshot()[-1:])[0]['t']
    late = ros.subscribe(JointState, f'{namespace}/joint_states', qos=latched)
    first = late.wait_for(1)[0]
    assert stamp_seconds(first) >= now - 1e-9, (
        f'a late subscriber got the state at t = {stamp_seconds(first)} s, the sim was at '
        f'{now} s')
