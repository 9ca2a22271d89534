"""One /clock on the graph: the decisions of clock.OneClock, and two namespaced sims."""

import re
import signal

from bags import read_with_rosbags
from rosgraph_msgs.msg import Clock
from sim_helpers import sim_args, wait_until
from test_recorder import wait_for_rows
from test_recorder_bag import recorder

from dpend_ros.ros.topics import clock  # noqa: I100


class Info:
    def __init__(self, name, gid):
        self.node_namespace, self.node_name, self.endpoint_gid = '/', name, gid


class FakeNode:
    """The graph as OneClock sees it: /clock publishers by node name and GID."""

    def __init__(self, name, gid, graph, log):
        self.name, self.gid, self.graph, self.log = name, gid, graph, log

    def get_fully_qualified_name(self):
        return '/' + self.name

    def create_publisher(self, *_args, **_options):
        self.graph[self.name] = self.gid
        return self.name

    def destroy_publisher(self, _publisher):
        del self.graph[self.name]

    def get_publishers_info_by_topic(self, topic):
        assert topic == '/clock'
        return [Info(n, g) for n, g in self.graph.items()]

    def count_publishers(self, topic):
        assert topic == '/clock'
        return len(self.graph)

    def get_logger(self):
        node = self

        class Logger:
            def warning(self, text):
                node.log.append((node.name, 'withdrew', text))

            def info(self, text):
                node.log.append((node.name, 'resumed', text))
        return Logger()


def run(clocks, seconds, start=0.0):
    now = start
    while now < start + seconds:
        for c in clocks:
            c.check(now)
        now += clock.PERIOD
    return now


def test_a_newcomer_withdraws_a_race_leaves_one_and_a_lone_one_comes_back():
    graph, log = {}, []
    old = clock.OneClock(FakeNode('old', b'\x02', graph, log))
    now = run([old], 3 * clock.STARTUP)
    new = clock.OneClock(FakeNode('new', b'\x01', graph, log))
    now = run([old, new], 3 * clock.STARTUP, now)
    assert list(graph) == ['old'] and [e[:2] for e in log] == [('new', 'withdrew')]
    assert '/old publishes /clock already' in log[0][2]
    # The old one goes: the one that withdrew publishes again, once.
    old.check(now, wanted=False)
    now = run([new], 3 * clock.STARTUP, now)
    assert list(graph) == ['new'] and log[-1][:2] == ('new', 'resumed')
    # Two started together (neither saw the other at first): one is left, for good.
    graph.clear()
    log.clear()
    a = clock.OneClock(FakeNode('a', b'\x05', graph, log))
    b = clock.OneClock(FakeNode('b', b'\x06', graph, log))
    run([a, b], 10 * clock.STARTUP)
    assert len(graph) == 1, graph
    # A publisher that never withdraws (another tool's): the sim leaves it the clock.
    graph.clear()
    log.clear()
    sim = clock.OneClock(FakeNode('sim', b'\x01', graph, log))
    now = run([sim], 3 * clock.STARTUP)
    graph['gazebo'] = b'\x09'
    run([sim], 3 * clock.STARTUP, now)
    assert list(graph) == ['gazebo'] and log[0][:2] == ('sim', 'withdrew')


def test_two_namespaced_sims_give_one_clock_and_a_recorder_its_own_sims_diagnostics(
        ros, launch, namespace, tmp_path):
    heard = ros.subscribe(Clock, '/clock')
    first = launch('sim', *sim_args(f'{namespace}/robot1'))
    wait_until(lambda: heard.snapshot(), what='/clock from the first sim')

    def published():
        ticks = [m.clock.sec + 1e-9 * m.clock.nanosec for m in heard.snapshot()]
        return ticks[-1] - ticks[0]
    # The first sim is past its own start (a sim's time runs no faster than the wall's
    # here), else both would take the other for the older and withdraw, and one come back.
    wait_until(lambda: published() > clock.STARTUP + 2 * clock.PERIOD,
               what="the first sim's /clock past its start")
    second = launch('sim', *sim_args(f'{namespace}/robot2', initial_phi1=0.5))
    sims = {'robot1': first, 'robot2': second}

    def withdrawn():
        return [n for n, s in sims.items() if 'publishes /clock already' in s.output()]
    # The newcomer withdraws; should discovery outlast its start, one of the two does.
    # (Two that start together both withdraw and one comes back: the unit test above.)
    wait_until(lambda: withdrawn(), timeout=40, what='one sim to leave /clock to the other')
    wait_until(lambda: ros.node.count_publishers('/clock') == 1, what='one /clock publisher')
    path = tmp_path / 'robot1.csv'
    rec = recorder(launch, f'{namespace}/robot1', path, 'format:=both')
    wait_for_rows(path, 300)
    start = len(heard.snapshot())
    wait_until(lambda: len(heard.snapshot()) >= start + 200, what='2 s more of /clock')
    assert rec.stop(signal.SIGINT) == 0
    assert len(withdrawn()) == 1, 'one clock left'
    assert len(re.findall('publishes /clock already', sims[withdrawn()[0]].output())) == 1
    ticks = [m.clock.sec + 1e-9 * m.clock.nanosec for m in heard.snapshot()[start:]]
    assert all(b > a for a, b in zip(ticks, ticks[1:])), 'one clock: never going back'
    messages, _connections = read_with_rosbags(tmp_path / 'robot1')
    names = {s.name for m, _s, _r in messages['/diagnostics'] for s in m.status}
    assert names == {f'{namespace}/robot1/dpend_sim: simulation'}, names
    recorded = [m.clock.sec + 1e-9 * m.clock.nanosec for m, _s, _r in messages['/clock']]
    assert recorded and all(b > a for a, b in zip(recorded, recorded[1:]))
