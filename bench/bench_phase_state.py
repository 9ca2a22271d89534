"""
Benchmark: what publishing phase_state with no subscriber costs (it goes out always).

Run with `make bench`, or in the built environment `python bench/bench_phase_state.py`.
It times the sim's own encode and publish of one sample on a transient-local publisher
with nobody subscribed, and prints the share of one core that takes at 100 Hz and 1 kHz.
"""

import time

import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
from dds import TestNode  # noqa: E402
from dpend_ros.core.model import physics  # noqa: E402
from dpend_ros.core.simulation.simulation import InitialConditions, Simulation  # noqa: E402
from dpend_ros.ros.topics import phase_state  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

COUNT = 20000


def main():
    ros = TestNode()
    try:
        publisher = ros.node.create_publisher(Float64MultiArray, '/bench_phase/phase_state',
                                              phase_state.qos())
        sim = Simulation(physics.Params(), InitialConditions(2.0, 2.5))
        msg = phase_state.make_message()
        sample = sim.sample()
        best = float('inf')
        for _ in range(3):
            began = time.perf_counter()
            for _ in range(COUNT):
                publisher.publish(phase_state.encode(msg, sample))
            best = min(best, (time.perf_counter() - began) / COUNT)
        print('## phase_state with no subscriber (transient local, depth '
              f'{phase_state.DEPTH})')
        print('| per sample (us) | share of one core at 100 Hz | at 1 kHz |')
        print('|---|---|---|')
        print(f'| {best * 1e6:.1f} | {best * 100 * 100:.3f} % | {best * 1000 * 100:.2f} % |')
    finally:
        ros.close()


if __name__ == '__main__':
    with benchlib.report('phase_state'):
        main()
