"""
Soak: the sim at 1 kHz with the recorder for a long run; the slope of their memory.

Run with `python bench/soak.py [--minutes 60]` in the built environment (not part of
`make bench`, for its length). It samples each process's RSS every 10 s, skips the first
tenth of the run as warm-up (the 2000-sample history and the buffers fill), and fits a
least-squares line to the rest.
"""

import argparse
import os
import tempfile
import time

import numpy as np

import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
from processes import RosProcess  # noqa: E402

PERIOD = 10.0


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--minutes', type=float, default=60.0, help='length of the run')
    options = parser.parse_args()
    workdir = tempfile.mkdtemp(prefix='dpend_soak_')
    path = os.path.join(workdir, 'soak.csv')
    args = ['--ros-args', '-r', '__ns:=/soak']
    sim = RosProcess('sim', *args, '-p', 'publish_rate:=1000.0')
    recorder = RosProcess('recorder', *args, '-p', f'output_path:={path}')
    samples = []
    try:
        began = time.monotonic()
        end = began + options.minutes * 60.0
        while time.monotonic() < end:
            samples.append((time.monotonic() - began, sim.rss(), recorder.rss()))
            time.sleep(PERIOD)
        samples.append((time.monotonic() - began, sim.rss(), recorder.rss()))
    finally:
        recorder.stop()
        sim.stop()
    data = np.array(samples)
    steady = data[data[:, 0] >= data[-1, 0] / 10.0]
    hours = steady[:, 0] / 3600.0
    print(f'## Soak: {options.minutes:g} min at 1 kHz with the recorder, RSS every '
          f'{PERIOD:g} s, first tenth skipped')
    print('| process | RSS after warm-up (MB) | RSS at the end (MB) | slope (MB/h) |')
    print('|---|---|---|---|')
    for column, name in ((1, 'sim'), (2, 'recorder')):
        mb = steady[:, column] / 1e6
        slope = np.polyfit(hours, mb, 1)[0]
        print(f'| {name} | {mb[0]:.1f} | {mb[-1]:.1f} | {slope:+.2f} |')
    closing = [line for line in recorder.output().splitlines() if 'recorded' in line]
    print('\n' + (closing[-1] if closing else recorder.output()))
    os.remove(path)
    os.rmdir(workdir)


if __name__ == '__main__':
    with benchlib.report('soak'):
        main()
