"""
One timeline per reader: which publisher a reader of the sim's topics follows.

A recorder, a bag or a web view follows one sim. When a replay or a second sim publishes
on the same topics, their messages are dropped, never mixed in: the intruder is named
once and its dropped messages are counted.

rclpy in Jazzy does not say which publisher sent a message (rmw's publisher_gid is not
in its MessageInfo: ros2/rclpy#1465), so:

- on phase_state the sim names itself in every message (:func:`phase_state.source_of
  <dpend_ros.ros.topics.phase_state.source_of>`: its node and a token of its run), and
  :class:`SourceFollower` follows one source by name, exactly;
- on the topics beside it, :class:`WriterFollower` follows one publisher by its
  publication sequence numbers, which count up by one per message of each publisher:
  while the graph shows a single publisher every message is kept; while it shows
  several, only the followed one's next number is.

Times in s (monotonic).
"""

#: A followed source silent this long (s) may be replaced by a new run of the same node.
SILENCE = 1.0
#: How long (s) a count of publishers from the graph is reused while it shows several.
GRAPH_PERIOD = 0.1


def endpoint_node(info):
    """Return the fully qualified name of the node behind a graph endpoint (TopicEndpointInfo)."""
    return f"{info.node_namespace.rstrip('/')}/{info.node_name}"


def node_of(source):
    """Return the node (its fully qualified name) of a phase_state source."""
    return source.split('#', 1)[0]


def started_at(source):
    """Return when a source's run began (s since the epoch, its token's), or None."""
    try:
        return int(source.split('#', 1)[1].split('.', 1)[1], 16) * 1e-9
    except (IndexError, ValueError):
        return None


class SourceFollower:
    """
    Follows the first phase_state source it takes; later ones are a restart or intruders.

    A new source of the followed node is a restart of that sim when its run began after
    the followed run's last message was sent (by their source timestamps: a recorder
    that lags behind on a loaded machine still tells), when the graph shows one
    phase_state publisher of that node, or when the followed run has been silent for
    :data:`SILENCE`; any other source is an intruder, whose messages are dropped.

    :param count_publishers: ``f(node) -> int``, the phase_state publishers of ``node``
        (a fully qualified name) that the graph shows now
    """

    FOLLOW, RESTART, FOREIGN = 'follow', 'restart', 'foreign'

    def __init__(self, count_publishers):
        self._count = count_publishers
        self.source = None
        self._last = None
        self._last_sent = None
        self._foreign = set()
        #: Dropped messages by intruding node.
        self.dropped = {}

    @property
    def node(self):
        """Return the followed node's fully qualified name, or None before the first."""
        return None if self.source is None else node_of(self.source)

    @property
    def last_sent(self):
        """Return the source timestamp (s since the epoch) of the last message followed."""
        return self._last_sent

    def take(self, source, now, sent=None):
        """
        Return what a message of ``source`` is, taken at ``now`` (monotonic s).

        ``sent`` is its source timestamp (s since the epoch), when known. FOLLOW,
        RESTART (a new run of the followed sim, followed from now on) or FOREIGN (to
        drop; counted in :attr:`dropped`).
        """
        if source == self.source:
            self._last, self._last_sent = now, sent
            return self.FOLLOW
        if self.source is None:
            self.source, self._last, self._last_sent = source, now, sent
            return self.FOLLOW
        began = started_at(source)
        later = (began is not None and self._last_sent is not None
                 and began > self._last_sent)
        if source not in self._foreign and node_of(source) == self.node and (
                later or now - self._last >= SILENCE or self._count(self.node) <= 1):
            self._foreign.add(self.source)  # the old run, should a message of it linger
            self.source, self._last, self._last_sent = source, now, sent
            return self.RESTART
        self._foreign.add(source)
        intruder = node_of(source)
        self.dropped[intruder] = self.dropped.get(intruder, 0) + 1
        return self.FOREIGN

    def is_new_intruder(self, source):
        """Return True for the first message dropped of ``source``'s node."""
        return self.dropped.get(node_of(source)) == 1


class WriterFollower:
    """
    Follows one publisher of a topic by its publication sequence numbers.

    :param count_publishers: ``f() -> int``, the topic's publishers on the graph now
    """

    def __init__(self, count_publishers):
        self._count = count_publishers
        self._last = None
        self._graph = (None, 0)
        self.dropped = 0

    def keep(self, sequence, now):
        """Return True to keep the message numbered ``sequence``, False to drop it."""
        if self._last is None or sequence == self._last + 1 or self._publishers(now) <= 1:
            # The next of the followed publisher, or the only one on the graph (a restart
            # of it, or a gap in what it kept for this reader).
            self._last = sequence
            return True
        self.dropped += 1
        return False

    def _publishers(self, now):
        when, count = self._graph
        if when is None or now - when >= GRAPH_PERIOD or count <= 1:
            count = self._count()
            self._graph = (now, count)
        return count
