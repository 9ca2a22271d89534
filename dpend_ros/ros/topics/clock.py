"""
The /clock topic: one publisher on the whole graph, however many sims and replays run.

/clock is global: namespaces do not separate it. A sim or a replay that finds another
node publishing /clock does not publish its own, and says so once; each run's own time
stays in its joint_states stamps and phase_state's t. :class:`OneClock` decides, from
the graph: a publisher that meets another within :data:`STARTUP` of starting is the
newcomer and withdraws; an older one lets a newcomer STARTUP to withdraw, then
withdraws itself if the newcomer's endpoint GID is the lower, or if the newcomer stays
2 STARTUP (a publisher that never withdraws, such as another tool's). A node that
withdrew publishes /clock again once no other node has for STARTUP and a random part of
another (so that two that withdrew together do not come back together).

Times in s (monotonic).
"""

import random

from dpend_ros.ros.follow import endpoint_node
from rosgraph_msgs.msg import Clock

TOPIC = '/clock'
TYPE = Clock
#: How long (s) a new publisher of /clock takes to see the others on the graph (discovery
#: on loopback takes up to about 3 s here).
STARTUP = 4.0
#: How often (s) the graph is looked at.
PERIOD = 0.5


def qos():
    """Return the QoS of /clock: the ROS default, as Gazebo's and rosbag2's."""
    return 10


class OneClock:
    """
    Owns a node's /clock publisher, present only while no other node publishes /clock.

    Its log says each time the node withdraws (a warning) or publishes again.

    :param node: the rclpy node
    :param options: for ``create_publisher`` (a lockstep loop's ``event_callbacks``)
    """

    def __init__(self, node, wanted=True, **options):
        self._node = node
        self._options = options
        self._fqn = node.get_fully_qualified_name()
        self.publisher = (node.create_publisher(TYPE, TOPIC, qos(), **options) if wanted
                          else None)
        self._since = None  # when this node last began publishing (None: at the first look)
        self._seen = {}     # other publishers' GIDs: when first seen
        self._alone = None  # when the graph last began to show no other publisher
        self._checked = None

    def _others(self):
        mine, others = None, []
        for info in self._node.get_publishers_info_by_topic(TOPIC):
            name = endpoint_node(info)
            gid = bytes(info.endpoint_gid)
            if name == self._fqn and mine is None and self.publisher is not None:
                mine = gid
            else:
                others.append((gid, name))
        return mine, others

    def check(self, now, wanted=True):
        """
        Look at the graph (every PERIOD); return the publisher to use, or None.

        :param wanted: False while the node is not to publish /clock at all (its
            endpoint then goes, so that it keeps no other node from publishing)
        """
        if not wanted:
            if self.publisher is not None:
                self._node.destroy_publisher(self.publisher)
                self.publisher, self._alone, self._since = None, None, None
            return None
        if self._checked is not None and now - self._checked < PERIOD:
            return self.publisher
        self._checked = now
        if self._since is None:
            self._since = now
        if self._node.count_publishers(TOPIC) <= (self.publisher is not None):
            # Alone on the graph: the count says so at a third of the cost of the list,
            # which the sim's thread would read twice a second, cold.
            mine, others = None, []
        else:
            mine, others = self._others()
        gids = {gid for gid, _ in others}
        self._seen = {g: self._seen.get(g, now) for g in gids}
        if self.publisher is not None and others:
            stayed = max(now - t for t in self._seen.values())
            lower = mine is None or any(gid < mine for gid in gids)
            if (now - self._since < STARTUP or (stayed >= STARTUP and lower)
                    or stayed >= 2 * STARTUP):
                self._withdraw(others[0][1])
        elif self.publisher is None:
            if others:
                self._alone = None
            elif self._alone is None:
                self._alone = now + STARTUP * random.random()
            elif now - self._alone >= STARTUP:
                self.publisher = self._node.create_publisher(
                    TYPE, TOPIC, qos(), **self._options)
                self._since, self._alone = now, None
                self._node.get_logger().info(
                    f'publishing {TOPIC}: no other node publishes it now')
        return self.publisher

    def _withdraw(self, other):
        self._node.destroy_publisher(self.publisher)
        self.publisher = None
        self._alone = None
        self._node.get_logger().warning(
            f'{other} publishes {TOPIC} already: this node does not publish its own '
            "(one clock for the graph); its own time is in joint_states' stamps and "
            "phase_state's t")
