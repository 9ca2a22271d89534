"""
The `/diagnostics` topic: the sim's health as diagnostic_msgs/DiagnosticArray, at 1 Hz.

As ROS drivers do (diagnostic_updater is not on the registries, so the array is built
here), so that rqt_robot_monitor, Foxglove and `ros2 topic echo /diagnostics` show it. One
DiagnosticStatus per sim, named after the node, with the level (OK, WARN, ERROR), the
reason, and the figures of :class:`dpend_ros.core.simulation.realtime.Health` as key-value pairs.
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

#: Global, as every driver's is: aggregators read one topic.
TOPIC = '/diagnostics'
TYPE = DiagnosticArray
HARDWARE_ID = 'dpend_ros simulated double pendulum'
LEVELS = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
          'ERROR': DiagnosticStatus.ERROR}


def qos():
    """Return the QoS of /diagnostics: the ROS default, as diagnostic_updater's."""
    return 10


def _number(value, unit=''):
    return f'{value:.6g}{unit}'


def values(health):
    """Return the ``[(key, value)]`` pairs of a Health, units in the keys."""
    jitter = health.jitter_us
    pairs = [
        ('achieved real-time factor', _number(health.real_time_factor)),
        ('requested real-time factor', _number(health.requested)),
    ]
    if jitter is None:
        pairs.append(('wake-up jitter (us)', 'no deadline this second'))
    else:
        pairs += [('wake-up jitter mean (us)', _number(jitter[0])),
                  ('wake-up jitter p50 (us)', _number(jitter[1])),
                  ('wake-up jitter p99 (us)', _number(jitter[2])),
                  ('wake-up jitter max (us)', _number(jitter[3]))]
    pairs += [
        ('samples late by over a period, this second', str(health.missed[0])),
        ('samples late by over a period, in all', str(health.missed[1])),
        ('energy balance error H - H0 - W (J)', _number(health.energy_error)),
        ('commands clamped to max_effort', str(health.clamps)),
        ('commands timed out', str(health.timeouts)),
        ('lockstep periods that waited for a command', str(health.lockstep_waits)),
        ('lockstep commands dropped from a full queue', str(health.dropped)),
        ('lockstep commands queued', str(health.queued)),
        ('simulated time (s)', _number(health.sim_time)),
    ]
    return pairs


def encode(msg, health, name, stamp):
    """Fill ``msg`` (a DiagnosticArray) with one status for ``health``; return it."""
    msg.header.stamp = stamp
    status = DiagnosticStatus(level=LEVELS[health.level], name=name, message=health.message,
                              hardware_id=HARDWARE_ID)
    status.values = [KeyValue(key=k, value=v) for k, v in values(health)]
    msg.status = [status]
    return msg


def make_message():
    """Return an empty DiagnosticArray for :func:`encode`."""
    return TYPE()
