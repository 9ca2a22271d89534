"""
Fixtures of the whole suite, with no ROS: the installed executables, stopped at the end.

The suite's floors: unit/ (the core, no rclpy), tools/ (plot and chaos, no rclpy), ros/
(DDS, the browser and the network namespaces, in a locked domain of the run's own) and
package/ (lint, the installed package, the layer contracts, the generated docs).
"""

from processes import RosProcess
import pytest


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
