"""
A DDS domain of this run's own, locked, and DDS kept on loopback: import before rclpy.

Importing this module sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID
that no concurrent run holds (a lock file per domain), for this process and every child.
The test suite's ROS conftest and the benchmarks import it first.
"""

import fcntl
import os
import tempfile

#: Domains tried for this run; a run locks one so that concurrent runs never share it.
_DOMAINS = range(1, 101)


def _lock_domain():
    hint = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    start = hint if hint in _DOMAINS else os.getpid()
    for offset in range(len(_DOMAINS)):
        domain = _DOMAINS[(start + offset) % len(_DOMAINS)]
        handle = open(os.path.join(tempfile.gettempdir(), f'dpend_ros_domain_{domain}.lock'),
                      'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError('no free ROS_DOMAIN_ID in 1..100')


# Set before rclpy is imported anywhere, so this process and every child use them.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
DOMAIN_ID, _DOMAIN_LOCK = _lock_domain()
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN_ID)
os.environ.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '0')
os.environ['PYTHONUNBUFFERED'] = '1'
