"""
Benchmark of dpend_recorder: the highest sample rate recorded without a drop, and CPU.

Run with `make bench`, or in the built environment `python bench/bench_recorder.py`.
Starts the installed `sim` and `recorder` on loopback, in a domain of its own.
"""

import csv
import os
import tempfile
import time

import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
from bench_sim import cpu_seconds  # noqa: E402, I100
from processes import RosProcess  # noqa: E402
from sim_helpers import rows_in  # noqa: E402

SCAN_RATES = (1000.0, 2000.0, 5000.0, 10000.0)
SCAN_SECONDS = 10.0
SUSTAIN_SECONDS = 60.0


def record(rate, seconds, workdir):
    """Record ``seconds`` at ``rate`` Hz; return rows, gaps, recorder CPU share, rows/s."""
    dt = min(1e-3, 1.0 / rate)
    namespace = f'/bench_rec_{int(rate)}_{int(seconds)}'
    path = os.path.join(workdir, f'{int(rate)}_{int(seconds)}.csv')
    sim = RosProcess('sim', '--ros-args', '-r', f'__ns:={namespace}', '-p', f'dt:={dt}',
                     '-p', f'publish_rate:={rate}')
    recorder = RosProcess('recorder', '--ros-args', '-r', f'__ns:={namespace}',
                          '-p', f'output_path:={path}')
    deadline = time.monotonic() + 30
    while rows_in(path) < 1:
        assert time.monotonic() < deadline, recorder.output()
        time.sleep(0.05)
    began_cpu, began, first = cpu_seconds(recorder.popen.pid), time.monotonic(), rows_in(path)
    time.sleep(seconds)
    elapsed = time.monotonic() - began
    share = (cpu_seconds(recorder.popen.pid) - began_cpu) / elapsed
    achieved = (rows_in(path) - first) / elapsed
    assert recorder.stop() == 0, recorder.output()
    assert sim.stop() == 0
    with open(path, newline='') as f:
        samples = [int(row['sample']) for row in csv.DictReader(f)]
    gaps = sum(b - a - 1 for a, b in zip(samples, samples[1:]))
    return len(samples), gaps, share, achieved


def main():
    print('# bench_recorder (sim and recorder over DDS on loopback)')
    print()
    print('| sample rate (Hz) | seconds | rows | missing | rows/s written | '
          'recorder CPU (one core) |')
    print('|---|---|---|---|---|---|')
    with tempfile.TemporaryDirectory() as workdir:
        best = None
        for rate in SCAN_RATES:
            rows, gaps, share, achieved = record(rate, SCAN_SECONDS, workdir)
            print(f'| {rate:.0f} | {SCAN_SECONDS:.0f} | {rows} | {gaps} | {achieved:.0f} | '
                  f'{share * 100:.1f} % |')
            if gaps == 0 and achieved >= 0.98 * rate:
                best = rate
        if best is not None:
            rows, gaps, share, achieved = record(best, SUSTAIN_SECONDS, workdir)
            print(f'| {best:.0f} | {SUSTAIN_SECONDS:.0f} | {rows} | {gaps} | {achieved:.0f} | '
                  f'{share * 100:.1f} % |')
            kept = gaps == 0 and achieved >= 0.98 * best
            verdict = 'sustained' if kept else 'NOT sustained'
            print(f'\nHighest scanned rate with zero drops: {best:.0f} Hz, {verdict} for '
                  f'{SUSTAIN_SECONDS:.0f} s.')
        _, _, share, _ = record(100.0, 30.0, workdir)
        print(f'Recorder CPU share of one core at 100 Hz: {share * 100:.1f} %')


if __name__ == '__main__':
    with benchlib.report('recorder'):
        main()
