"""The real `mppi` against the real `sim`: in real time, in lockstep, and its parameters."""

import math

from dpend_ros.core.benchmark import protocols
from dpend_ros.ros.harness import trial
from processes import run_tool
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sim_helpers import rows_in, set_parameters, wait_until
from test_recorder import read_csv


def upright(row):
    """Return whether the lower rod ends above 95 % of the top (v3 counts above 90 %)."""
    return -math.cos(row['phi1']) * 0.2 - math.cos(row['phi2']) * 0.3 > 0.95 * 0.5


def test_swings_up_and_balances_in_real_time_against_a_free_running_sim(
        ros, launch, namespace, tmp_path):
    """
    The pendubot board's plant at 500 Hz, free-running: the node keeps up with the sim.

    The test sees the free-running path (samples taken as they come, the newest after a
    plan, the knots kept by the stamps) at a quarter of real time, a loose bound: beside
    the suite's other workers on two cores, a run at full real time fell once (CI), and
    one at half real time too, its LQR catching and letting go every 0.3 s from 4 to 14 s
    as its answers came late. Full real time is bench_mppi's to measure (a plan takes a
    few ms of its 20 ms knot). The acrobot's runs here are in lockstep below.
    """
    proto = protocols.protocol('v2', 'pendubot')
    path = tmp_path / 'realtime.csv'
    recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}', '-p',
                      f'output_path:={path}', '-p', 'flush_period:=0.05')
    controller = launch('mppi', *trial.mppi_arguments(proto, namespace, 'dpend_mppi'))
    # Paused until the node has designed itself from the sim's parameters.
    launch('sim', *trial.sim_arguments(proto, namespace, lockstep=False,
                                       real_time_factor=0.25))
    controller.wait_for_output('plans of')
    assert '(rolled out in numba)' in controller.output()
    assert set_parameters(ros, f'{namespace}/dpend_sim', paused=False)[0].successful
    wait_until(lambda: rows_in(path) > 16.0 / proto.dt, timeout=180.0,
               what='16 s of simulated time', alive=[controller, recorder])
    assert recorder.stop() == 0
    _, rows = read_csv(path)
    rows = rows[:round(16.0 / proto.dt)]
    # Up for good within 12 s (about 3 s here, in process as over ROS: bench_mppi), and
    # held to the end: balanced, not swung through.
    down = [r['t'] for r in rows if not upright(r)]
    assert not down or down[-1] < 12.0, (
        f'not up for good by 12 s: down at {down[-1]:.3f} s (up first at '
        f"{next((r['t'] for r in rows if upright(r)), None)} s)\n"
        f'{controller.output()[-3000:]}')
    assert all(abs(r['tau1']) <= proto.limits[0] and abs(r['tau2']) <= proto.limits[1]
               for r in rows)
    assert 'balancing with the LQR' in controller.output()


def test_in_lockstep_it_is_the_in_process_controller_bit_for_bit(tmp_path, namespace):
    """Knocked runs: planning, catching and letting go, the same torques over ROS."""
    common = ('simulation', '--version', 'v3', '--robot', 'acrobot', '--duration', '8',
              '--seed', '3', '--controller', 'mppi')
    for out, extra in (('in_process', ()),
                       ('ros', ('--node', 'dpend_mppi', '--start', '--namespace', namespace))):
        done = run_tool('benchmark', *common, '--output', str(tmp_path / out), *extra,
                        timeout=300)
        assert done.returncode == 0 and 'Traceback' not in done.stderr, done.stderr
    ours = (tmp_path / 'ros' / 'sim_swingup.csv').read_bytes()
    assert ours == (tmp_path / 'in_process' / 'sim_swingup.csv').read_bytes()
    knocked = (tmp_path / 'ros' / 'leaderboard_entry.csv').read_text().splitlines()[1]
    assert knocked.startswith('dpend_mppi,')


def test_a_bad_gain_is_refused_and_the_design_goes_on(ros, launch, namespace):
    """Without numba (DPEND_ROS_NUMBA=0) too: it says so once, and plans in numpy."""
    proto = protocols.protocol('v2', 'pendubot')
    launch('sim', *trial.sim_arguments(proto, namespace, lockstep=False,
                                       real_time_factor=1.0, paused=False))
    controller = launch('mppi', *trial.mppi_arguments(proto, namespace, 'dpend_mppi'),
                        prefix=('env', 'DPEND_ROS_NUMBA=0'))
    controller.wait_for_output('plans of 128 samples')
    assert '(rolled out in numpy)' in controller.output()
    assert controller.output().count('numba is not installed') == 1
    node = f'{namespace}/dpend_mppi'

    def set_values(**values):
        request = SetParameters.Request(parameters=[
            Parameter(n, value=v).to_parameter_msg() for n, v in values.items()])
        return ros.call(SetParameters, f'{node}/set_parameters', request).results
    refused, = set_values(release_cost=10.0)
    assert not refused.successful and 'release_cost must be >= catch_cost' in refused.reason
    taken, = set_values(samples=64)
    assert taken.successful
    controller.wait_for_output('plans of 64 samples')
    assert controller.popen.poll() is None


def test_a_bad_start_up_parameter_is_one_line(namespace):
    done = run_tool('mppi', '--ros-args', '-r', f'__ns:={namespace}', '-p', 'mode:=full',
                    timeout=60)
    assert done.returncode == 1
    assert 'mode must be one of pendubot, acrobot' in done.stderr
    assert 'Traceback' not in done.stderr
