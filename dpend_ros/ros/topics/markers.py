"""
The ``markers`` topic: the pendulum as a visualization_msgs/MarkerArray.

RViz and Foxglove draw it with no URDF and no TF. The pendulum swings in the x-z plane of
``fixed_frame``, z up, pivot at the origin: physics.positions' (x, y) is the point
(x, 0, y), the same plane as urdf/dpend.urdf.xacro (joint axes along -y).

The module owns the topic's name, rate, QoS and the marker layout (ids); the sim node
only feeds it samples.
"""

import collections

from builtin_interfaces.msg import Duration
from dpend_ros.core.model import physics
from dpend_ros.core.validate import check_trail_length
from geometry_msgs.msg import Point
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

TOPIC = 'markers'
#: Markers per second of wall time: a display rate, not the sample rate.
RATE = 30.0
DEFAULT_FIXED_FRAME = 'world'
#: Simulated time (s) the trail of the lower bob covers.
DEFAULT_TRAIL_LENGTH = 2.0
#: Points the trail holds at most, whatever the sample rate (a bound on memory and CPU).
MAX_TRAIL_POINTS = 5000
NAMESPACE = 'dpend'
#: Marker ids, stable so that displays replace rather than add.
PIVOT, RODS, BOB1, BOB2, TRAIL, GHOSTS = range(6)
#: Bob diameter (m) for a mass of 1 kg; the diameter grows as the cube root of the mass,
#: so that the volume is proportional to it.
BOB_DIAMETER = 0.12
ROD_WIDTH = 0.025
PIVOT_DIAMETER = 0.05


class Pacer:
    """
    When to send markers: :data:`RATE` a second of wall time on average, at samples.

    Each send is due a period after the last one was due, not after it was sent: samples
    at 100 Hz then give sends 30 and 40 ms apart, 30 a second (waiting a period from each
    send would wait for the 40 ms sample every time, 25 a second). After a gap (a pause,
    a slow sample) it starts afresh rather than sending a burst to catch up.
    """

    def __init__(self, rate=RATE):
        self.period = 1.0 / rate
        self._due = -float('inf')

    def due(self, now):
        """Return whether markers go out at wall time ``now`` (s); if so, count them sent."""
        if now < self._due:
            return False
        following = self._due + self.period
        self._due = following if following > now else now + self.period
        return True


def qos():
    """Return the markers QoS: reliable, depth 1, volatile (a display wants the latest)."""
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)


def bob_diameter(mass):
    """Return the drawn diameter (m) of a bob of ``mass`` (kg)."""
    return BOB_DIAMETER * mass ** (1.0 / 3.0)


def point(x, y):
    """Return the geometry_msgs/Point of plane coordinates (x, y) in m (y up)."""
    return Point(x=float(x), y=0.0, z=float(y))


def _colour(r, g, b, a=1.0):
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _marker(marker_id, kind, colour):
    marker = Marker()
    marker.ns = NAMESPACE
    marker.id = marker_id
    marker.type = kind
    marker.action = Marker.ADD
    marker.pose.orientation.w = 1.0
    marker.color = colour
    marker.lifetime = Duration()  # forever: each message replaces the last
    return marker


class Painter:
    """
    Build the MarkerArray of the latest sample, with a trail of the lower bob.

    The trail keeps angles, not points, so that it follows l1 and l2 when they change.
    """

    def __init__(self, fixed_frame=DEFAULT_FIXED_FRAME, trail_length=DEFAULT_TRAIL_LENGTH):
        self.fixed_frame = fixed_frame
        self.trail_length = check_trail_length(trail_length)
        self._trail = collections.deque(maxlen=MAX_TRAIL_POINTS)
        self._episode = None
        self._pivot = _marker(PIVOT, Marker.SPHERE, _colour(0.3, 0.3, 0.3))
        self._pivot.scale.x = self._pivot.scale.y = self._pivot.scale.z = PIVOT_DIAMETER
        self._rods = _marker(RODS, Marker.LINE_STRIP, _colour(0.2, 0.2, 0.25))
        self._rods.scale.x = ROD_WIDTH
        self._bob1 = _marker(BOB1, Marker.SPHERE, _colour(0.12, 0.47, 0.71))
        self._bob2 = _marker(BOB2, Marker.SPHERE, _colour(0.84, 0.15, 0.16))
        self._trail_marker = _marker(TRAIL, Marker.LINE_STRIP, _colour(0.84, 0.15, 0.16))
        self._trail_marker.scale.x = ROD_WIDTH / 3.0
        # The ghosts' rods, faint, as one list of segments.
        self._ghosts = _marker(GHOSTS, Marker.LINE_LIST, _colour(0.45, 0.45, 0.65, 0.35))
        self._ghosts.scale.x = ROD_WIDTH / 2.0
        self.message = MarkerArray(markers=[
            self._pivot, self._rods, self._bob1, self._bob2, self._trail_marker,
            self._ghosts])

    def configure(self, fixed_frame, trail_length):
        """Set the frame and the trail length (s of simulated time)."""
        self.fixed_frame = fixed_frame
        self.trail_length = check_trail_length(trail_length)

    def clear(self):
        """Forget the trail (nobody watched, or a new episode began)."""
        self._trail.clear()

    def add(self, sample):
        """Remember a sample's angles for the trail; a new episode starts a new trail."""
        if sample.episode != self._episode:
            self._episode = sample.episode
            self._trail.clear()
        self._trail.append((sample.t, sample.state[0], sample.state[1]))

    def paint(self, sample, sec, nanosec):
        """
        Return the MarkerArray for ``sample`` (reused: publish it before the next call).

        ``sec`` and ``nanosec`` are the sample's stamp, as the sim stamps its other topics.
        """
        params = sample.params
        x1, y1, x2, y2 = physics.positions(sample.state[0], sample.state[1], params)
        for marker in self.message.markers:
            marker.header.frame_id = self.fixed_frame
            marker.header.stamp.sec = sec
            marker.header.stamp.nanosec = nanosec
        self._rods.points = [point(0.0, 0.0), point(x1, y1), point(x2, y2)]
        for marker, (x, y), mass in ((self._bob1, (x1, y1), params.m1),
                                     (self._bob2, (x2, y2), params.m2)):
            marker.pose.position = point(x, y)
            marker.scale.x = marker.scale.y = marker.scale.z = bob_diameter(mass)
        self._paint_trail(sample.t, params)
        self._paint_ghosts(sample.ghosts, params)
        return self.message

    def _paint_ghosts(self, ghosts, params):
        points = []
        for phi1, phi2 in ghosts:
            x1, y1, x2, y2 = physics.positions(phi1, phi2, params)
            points += [point(0.0, 0.0), point(x1, y1), point(x1, y1), point(x2, y2)]
        self._ghosts.action = Marker.ADD if points else Marker.DELETE
        self._ghosts.points = points

    def _paint_trail(self, now, params):
        trail = self._trail
        while trail and trail[0][0] < now - self.trail_length:
            trail.popleft()
        count = len(trail)
        points = []
        colours = []
        for i, (_t, phi1, phi2) in enumerate(trail):
            _x1, _y1, x2, y2 = physics.positions(phi1, phi2, params)
            points.append(point(x2, y2))
            # Fades from transparent (oldest) to opaque (newest).
            colours.append(_colour(0.84, 0.15, 0.16, (i + 1) / count))
        # RViz warns about a line strip of fewer than two points: hide it instead.
        self._trail_marker.action = Marker.ADD if count >= 2 else Marker.DELETE
        self._trail_marker.points = points
        self._trail_marker.colors = colours
