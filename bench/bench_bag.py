"""
Benchmark of the recorder's bags against its CSV: bytes per sample and CPU, in one run.

Run with `make bench`, or in the built environment `python bench/bench_bag.py`. Starts
the installed `sim` and `recorder` on loopback; the anchor is the CSV recorder of the
same rate in the same run.
"""

import os
import re
import tempfile
import time

import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
from bench_sim import cpu_seconds  # noqa: E402, I100
from processes import RosProcess  # noqa: E402

SECONDS = 20.0
RATES = (100.0, 1000.0)
FORMATS = ('csv', 'bag', 'both')


def size_of(path):
    if os.path.isdir(path):
        return sum(os.path.getsize(os.path.join(path, n)) for n in os.listdir(path))
    return os.path.getsize(path) if os.path.exists(path) else 0


def record(rate, fmt, workdir):
    """Record SECONDS at ``rate`` Hz in ``fmt``; return samples, CSV bytes, bag bytes, CPU."""
    namespace = f'/bench_bag_{int(rate)}_{fmt}'
    base = os.path.join(workdir, f'{int(rate)}_{fmt}')
    path = base + '.csv' if fmt != 'bag' else base
    sim = RosProcess('sim', '--ros-args', '-r', f'__ns:={namespace}', '-p',
                     f'publish_rate:={rate}', '-p', 'publish_clock:=false')
    recorder = RosProcess('recorder', '--ros-args', '-r', f'__ns:={namespace}',
                          '-p', f'output_path:={path}', '-p', f'format:={fmt}')
    try:
        recorder.wait_for_output('recording', timeout=30)
        time.sleep(2.0)  # past start-up and discovery
        began_cpu, began = cpu_seconds(recorder.popen.pid), time.monotonic()
        time.sleep(SECONDS)
        share = (cpu_seconds(recorder.popen.pid) - began_cpu) / (time.monotonic() - began)
    finally:
        assert recorder.stop() == 0, recorder.output()
        sim.stop()
    found = re.search(r'recorded (\d+) samples.*?(, no gaps|missing)', recorder.output())
    samples = int(found.group(1))
    csv_bytes = size_of(base + '.csv') if fmt != 'bag' else 0
    bag_bytes = size_of(base) if fmt != 'csv' else 0
    return samples, csv_bytes, bag_bytes, share, found.group(2) == ', no gaps'


def main():
    print('## Bags against the CSV (the recorder, sim on loopback)')
    print()
    print(f'{SECONDS:.0f} s at each rate. A bag holds every topic of the sim (joint_states, '
          'phase_state, hamiltonian, effort_commands, ghost_states, /diagnostics), '
          'zstd-compressed MCAP chunks flushed every 0.5 s; its bytes per sample count '
          'them all. The anchor is the CSV recorder at the same rate, in this run.')
    print()
    print('| rate (Hz) | format | samples | CSV bytes/sample | bag bytes/sample | '
          'recorder CPU (one core) | CPU against csv | gaps |')
    print('|---|---|---|---|---|---|---|---|')
    with tempfile.TemporaryDirectory() as workdir:
        for rate in RATES:
            anchor = None
            for fmt in FORMATS:
                samples, csv_bytes, bag_bytes, share, clean = record(rate, fmt, workdir)
                anchor = share if fmt == 'csv' else anchor
                per = [f'{b / samples:.0f}' if b else '' for b in (csv_bytes, bag_bytes)]
                print(f'| {rate:.0f} | {fmt} | {samples} | {per[0]} | {per[1]} | '
                      f'{share:.1%} | {share / anchor:.2f}x | '
                      f'{"none" if clean else "SOME"} |')
                if fmt == 'bag':
                    benchlib.figure(f'bag_bytes_{int(rate)}', f'{bag_bytes / samples:.0f}')
                    benchlib.figure(f'bag_cpu_{int(rate)}', f'{share:.1%}')


if __name__ == '__main__':
    with benchlib.report('bag'):
        main()
