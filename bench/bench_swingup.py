"""
Swing-up times of the shipped controllers, in process on the core, as lockstep runs them.

For config/swingup_pendubot.yaml and config/swingup_acrobot.yaml: each published sample
(100 Hz) is answered by the controller, and its command drives the period that follows,
as the sim in lockstep does with the swingup node. Reported: the first time from which
the pendulum stays within 0.05 rad of upright with |omega| < 0.1 rad/s to the end of the
run, the largest torque, and the run's CPU time against its simulated time.

Run with `make bench`, or in the built environment `python bench/bench_swingup.py`.
"""

import math
import os
import time

import benchlib
from dpend_ros.core.control.swingup import Controller, Gains
from dpend_ros.core.simulation.commands import clamp
from dpend_ros.core.simulation.config import SimConfig
from dpend_ros.core.simulation.simulation import Simulation
from dpend_ros.ros.nodes.sim_node import PARAMETERS
import yaml

#: Simulated time of each run (s).
T_END = 30.0


def upright(sample):
    phi1, phi2 = sample.state[:2]
    return (abs(math.remainder(phi1 - math.pi, 2 * math.pi)) < 0.05
            and abs(math.remainder(phi2 - math.pi, 2 * math.pi)) < 0.05
            and max(map(abs, sample.omega)) < 0.1)


def run(mode):
    path = os.path.join(benchlib.SOURCE, 'config', f'swingup_{mode}.yaml')
    with open(path) as f:
        shipped = yaml.safe_load(f)
    values = {name: default for name, (default, _desc) in PARAMETERS.items()}
    values.update(shipped['/**/dpend_sim']['ros__parameters'])
    config = SimConfig.from_values(values)
    gains = shipped['/**/dpend_swingup']['ros__parameters']
    controller = Controller(config.params, mode, 1.0 / config.publish_rate,
                            config.max_effort,
                            Gains(gains['energy_gain'], gains['elbow_stiffness'],
                                  gains['catch_cost'], tuple(gains['lqr_q']), gains['lqr_r']))
    sim = Simulation(config.params, config.initial, config.dt, config.publish_rate,
                     config.integrator, config.max_effort, config.command_timeout)
    sim.hold_commands(True)
    sample = sim.sample()
    since, peak = None, 0.0
    began = time.process_time()
    while sample.t < T_END:
        tau = controller.torques(*sample.state[:2], *sample.omega)
        sim.apply_effort(clamp(tau, config.max_effort))
        peak = max(peak, *map(abs, tau))
        sample = sim.advance(sim.next_sample_time(), 10 ** 6)[-1]
        if upright(sample):
            since = sample.t if since is None else since
        else:
            since = None
    cpu = time.process_time() - began
    return since, peak, config.max_effort, cpu


def main():
    print('## Swing-up from hanging at rest, 0.01 rad off the bottom (100 Hz control, '
          f'{T_END:g} s)')
    print()
    print('| config | upright from | largest torque | max_effort | CPU / simulated time |')
    print('|---|---:|---:|---:|---:|')
    for mode in ('pendubot', 'acrobot'):
        since, peak, limits, cpu = run(mode)
        held = 'never' if since is None else f'{since:.2f} s'
        print(f'| swingup_{mode}.yaml | {held} | {peak:.2f} N m | {list(limits)} N m | '
              f'{cpu / T_END:.3f} |')
        benchlib.figure(f'{mode}_s', held)
    print()
    print('"Upright from": within 0.05 rad of (pi, pi) with |omega| < 0.1 rad/s from then to '
          'the end of the run.')


if __name__ == '__main__':
    with benchlib.report('swingup'):
        main()
