"""
Fixtures of the whole suite, with no ROS: the installed executables, stopped at the end.

The suite's floors: unit/ (the core, no rclpy), tools/ (plot and chaos, no rclpy), ros/
(DDS, the browser and the network namespaces, in a locked domain of the run's own) and
package/ (lint, the installed package, the layer contracts, the generated docs).
"""

import os

from processes import RosProcess
import pytest


def need(condition, reason):
    """
    Skip the calling test unless ``condition``, saying why; under CI=true, fail instead.

    CI installs every tool that the tests need (.ci/run), so a missing one there is a
    broken install, not a reason to pass quietly.
    """
    if condition:
        return
    if os.environ.get('CI') == 'true':
        pytest.fail(f'CI=true, and {reason}', pytrace=False)
    pytest.skip(reason)


@pytest.fixture
def launch():
    """Start executables; every one still running at the end is stopped with SIGINT."""
    started = []

    def start(name, *args, **kwargs):
        process = RosProcess(name, *args, **kwargs)
        started.append(process)
        return process

    yield start
    # Every process is stopped even when stopping one of them fails.
    failures = []
    for process in started:
        if process.popen.poll() is None:
            try:
                process.stop()
            except AssertionError as error:
                failures.append(str(error))
    assert not failures, '\n'.join(failures)
