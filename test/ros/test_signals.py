"""Ctrl-C under `ros2 launch`: each node gets SIGINT twice and still exits cleanly."""

import os
import signal

import pytest


@pytest.mark.parametrize('name, args, ready', [
    ('sim', [], 'simulating m1='),
    ('view', ['-p', 'port:=0'], 'open http://'),
    ('swingup', [], 'waiting for'),
    ('recorder', ['-p', 'output_path:={tmp}/run.csv'], 'recording'),
])
def test_a_second_sigint_during_shutdown_is_harmless(launch, namespace, tmp_path, name, args,
                                                     ready):
    # The terminal signals the whole process group, and launch forwards the signal too.
    process = launch(name, '--ros-args', '-r', f'__ns:={namespace}',
                     *(a.format(tmp=tmp_path) for a in args))
    process.wait_for_output(ready)
    os.kill(process.popen.pid, signal.SIGINT)
    os.kill(process.popen.pid, signal.SIGINT)
    assert process.popen.wait(60) == 0  # a deadline: a recorder drains, then writes
    assert 'Traceback' not in process.output() and 'KeyboardInterrupt' not in process.output()
