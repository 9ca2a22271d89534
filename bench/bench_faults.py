"""
Benchmark: a late recorder's time to its first sample, and the loss it survives.

Run with `make bench`, or in the built environment `python bench/bench_faults.py` (the
two-host part needs root, iproute2 and iptables, and is skipped with a reason without
them). The recorder flushes every 10 ms here, so the time to the first row on disk is
the time to the first sample, to within that.
"""

import os
import re
import tempfile
import time

import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
import netns  # noqa: E402
from processes import RosProcess  # noqa: E402
from sim_helpers import rows_in  # noqa: E402

LATE = 3.0
RECORD = 10.0


def first_sample(path):
    with open(path) as f:
        header = f.readline().strip().split(',')
        return int(f.readline().split(',')[header.index('sample')])


def late_recording(workdir, tag, on_sim=(), on_recorder=()):
    """
    Start the sim, then the recorder LATE s later; record RECORD s.

    Returns the time (s) from the recorder's start to its first row, the first sample it
    recorded, and its closing line.
    """
    path = os.path.join(workdir, f'{tag}.csv')
    args = ['--ros-args', '-r', f'__ns:=/bench_{tag}']
    sim = RosProcess('sim', *args, prefix=on_sim)
    try:
        time.sleep(LATE)  # the fault being measured: a recorder that starts late
        began = time.monotonic()
        recorder = RosProcess('recorder', *args, '-p', f'output_path:={path}', '-p',
                              'flush_period:=0.01', prefix=on_recorder)
        while rows_in(path) < 1:
            assert time.monotonic() - began < 60, recorder.output()
            time.sleep(0.005)
        to_first = time.monotonic() - began
        time.sleep(RECORD)
        recorder.stop()
    finally:
        sim.stop()
    closing = re.findall(r'recorded .*', recorder.output())
    return to_first, first_sample(path), closing[-1] if closing else recorder.output()


def main():
    workdir = tempfile.mkdtemp(prefix='dpend_bench_faults_')
    print(f'## A recorder started {LATE:g} s after the sim (100 Hz), {RECORD:g} s recorded')
    print('| path | UDP loss each way | time to first sample (s) | first sample | closing '
          'line |')
    print('|---|---|---|---|---|')
    for run in range(3):
        to_first, first, closing = late_recording(workdir, f'loopback{run}')
        print(f'| loopback | 0 | {to_first:.2f} | {first} | {closing.split(".csv ")[-1]} |')
    try:
        for loss in (0.0, 0.2, 0.3, 0.4, 0.5):
            with netns.two_hosts() as ((on_a, on_b), names, links):
                if loss:
                    for name, link in zip(names, links):
                        netns.drop(name, link, loss)
                to_first, first, closing = late_recording(
                    workdir, f'hosts{int(loss * 100)}', on_a, on_b)
            print(f'| two namespaces | {loss:.0%} | {to_first:.2f} | {first} | '
                  f'{closing.split(".csv ")[-1]} |')
    except netns.Unavailable as reason:
        print(f'\ntwo-host part skipped: {reason}')


if __name__ == '__main__':
    with benchlib.report('faults'):
        main()
