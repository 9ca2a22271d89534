"""Fixtures of the ROS tests: a locked DDS domain of the run's own and a test node."""

import itertools
import os
import subprocess

from dds import TestNode  # first: it sets the domain before rclpy is imported
from needs import need
import pytest

_names = itertools.count()
_HERE = os.path.dirname(os.path.abspath(__file__))


def pytest_collection_modifyitems(items):
    """
    Mark this floor's tests ``dds``, but those marked ``in_process``.

    make test runs the ``in_process`` ones (installed executables that open no DDS and
    keep a core busy) beside tools/ and package/, and the ``dds`` ones after them: a
    lockstep test's round trips wait on the cores, so CPU-bound runs beside them slow
    them several times over (CI).
    """
    for item in items:
        if str(item.path).startswith(_HERE + os.sep) and \
                item.get_closest_marker('in_process') is None:
            item.add_marker(pytest.mark.dds)


@pytest.fixture
def namespace():
    """Give each test a namespace, so a late message of another test cannot leak in."""
    return f'/t{os.getpid()}_{next(_names)}'


@pytest.fixture
def small_disk(tmp_path):
    """Yield a 256 KiB tmpfs, to fill: a full disk in a few seconds. Unmounted at the end."""
    need(os.geteuid() == 0, 'mounting a small tmpfs needs root')
    mount = tmp_path / 'small'
    mount.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=256k', 'tmpfs', str(mount)],
                          capture_output=True, text=True)
    need(done.returncode == 0, f'cannot mount a tmpfs here: {done.stderr.strip()}')
    try:
        yield mount
    finally:
        subprocess.run(['umount', '-l', str(mount)], check=False)


@pytest.fixture(scope='session')
def ros_session():
    node = TestNode()
    yield node
    node.close()


@pytest.fixture
def ros(ros_session):
    """Yield the test process's node; what a test subscribes to ends with the test."""
    yield ros_session
    ros_session.unsubscribe_all()
    ros_session.close_clients()
