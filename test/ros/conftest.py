"""Fixtures of the ROS tests: a locked DDS domain of the run's own and a test node."""

import itertools
import os

from dds import TestNode  # first: it sets the domain before rclpy is imported
import pytest

_names = itertools.count()


@pytest.fixture
def namespace():
    """Give each test a namespace, so a late message of another test cannot leak in."""
    return f'/t{os.getpid()}_{next(_names)}'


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
