"""dpend_sim's paused parameter and its markers topic, over DDS."""

import math
import time

from dpend_ros.core.model import physics
from dpend_ros.ros.topics import markers, phase_state
import pytest
from sim_helpers import (
    check_consecutive, phase_rows, row_params, set_parameters, sim_args, wait_until)
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

#: Wall time (s) over which a paused sim must publish nothing.
QUIET = 1.0
#: Wall time (s) without a sample after which what was under way has arrived.
SETTLE = 0.3


def stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_paused_freezes_time_and_resumes_without_catching_up(ros, launch, namespace):
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    launch('sim', *sim_args(namespace))
    node = f'{namespace}/dpend_sim'
    phases.wait_for(30)
    assert set_parameters(ros, node, paused=True)[0].successful
    # Whatever was on its way when the pause applied has arrived once the count has stood
    # still for SETTLE s (far longer than a sample's way over loopback, and than a poll);
    # then nothing more may come for QUIET seconds.
    still = {'count': -1, 'since': time.monotonic()}

    def settled():
        count = len(phases.messages)
        if count != still['count']:
            still.update(count=count, since=time.monotonic())
        return time.monotonic() - still['since'] >= SETTLE
    wait_until(settled, what='the paused sim to stop publishing')
    frozen = len(phases.messages)
    deadline = time.monotonic() + QUIET
    while time.monotonic() < deadline:
        assert len(phases.messages) == frozen, 'a paused sim published'
        time.sleep(0.02)

    # A reset is served while paused, and publishes the new episode's first sample.
    assert ros.call(Trigger, f'{namespace}/reset', Trigger.Request()).success
    wait_until(lambda: len(phases.messages) == frozen + 1, what='the reset sample')
    rows = phase_rows(phases.snapshot())
    assert rows[-1]['episode'] == rows[-2]['episode'] + 1
    assert rows[-1]['t'] >= rows[-2]['t']

    paused_at = rows[-1]
    resumed_wall = time.time()
    assert set_parameters(ros, node, paused=False)[0].successful
    phases.wait_for(frozen + 1 + 50)
    messages = phases.snapshot()
    after = phase_rows(messages)[frozen + 1:]
    # Time goes on from where it stood, step by step.
    check_consecutive(paused_at, after[0], 1e-3)
    assert after[0]['t'] - paused_at['t'] < 0.0105
    # No burst: 50 samples at 100 samples/s take about 0.5 s of wall time, not a flash.
    sent = phases.sent[frozen + 1:frozen + 51]
    assert sent[-1] - resumed_wall > 0.35, 'resuming caught up the pause in a burst'


def rows_through(phases, t):
    """
    Return the phase_state rows by time once they reach ``t`` (s).

    Markers and phase_state are two topics with two readers: a marker can arrive before
    the sample it draws.
    """
    wait_until(lambda: phases.messages and phase_rows(phases.messages[-1:])[0]['t'] >= t,
               what=f'phase_state up to t = {t} s')
    return {round(r['t'], 6): r for r in phase_rows(phases.snapshot())}


def check_markers(array, row, frame):
    """Check that the markers of one sample draw its state with its parameters."""
    by_id = {m.id: m for m in array.markers}
    assert set(by_id) == {markers.PIVOT, markers.RODS, markers.BOB1, markers.BOB2,
                          markers.TRAIL, markers.GHOSTS}
    params = row_params(row)
    x1, y1, x2, y2 = physics.positions(row['phi1'], row['phi2'], params)
    for marker in array.markers:
        assert marker.header.frame_id == frame
        assert marker.ns == markers.NAMESPACE
    rods = [(p.x, p.y, p.z) for p in by_id[markers.RODS].points]
    expected = [(0.0, 0.0, 0.0), (x1, 0.0, y1), (x2, 0.0, y2)]
    assert max(abs(a - b) for p, q in zip(rods, expected) for a, b in zip(p, q)) < 1e-12
    for marker_id, (x, y), mass in ((markers.BOB1, (x1, y1), params.m1),
                                    (markers.BOB2, (x2, y2), params.m2)):
        bob = by_id[marker_id]
        assert bob.type == Marker.SPHERE
        assert abs(bob.pose.position.x - x) < 1e-12 and abs(bob.pose.position.z - y) < 1e-12
        assert math.isclose(bob.scale.x, markers.bob_diameter(mass), rel_tol=1e-12)
    return by_id


@pytest.mark.parametrize('sample_rate, sent', [(100.0, 30), (1000.0, 30), (60.0, 30),
                                               (20.0, 20)])
def test_the_markers_pace_is_their_rate_at_samples(sample_rate, sent):
    # Wall times of samples on a quiet machine, a second and some of them: the sends fall
    # on samples, their rate is RATE's (or every sample, when samples are fewer).
    pacer = markers.Pacer()
    times = [k / sample_rate for k in range(int(3 * sample_rate))]
    sends = [t for t in times if pacer.due(t)]
    assert markers.RATE == 30.0
    assert len([t for t in sends if 1.0 <= t < 2.0]) == sent
    # After a pause of 5 s, one send, not a burst to catch up.
    assert pacer.due(8.0) and not pacer.due(8.0 + 0.5 / markers.RATE)


def test_markers_draw_each_state_at_a_display_rate(ros, launch, namespace):
    # Transient local, as the sim keeps it: this reader may match after the markers' one,
    # and still gets the samples that the first markers draw.
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state', phase_state.qos())
    drawn = ros.subscribe(MarkerArray, f'{namespace}/{markers.TOPIC}', 10)
    launch('sim', *sim_args(namespace, fixed_frame='map', trail_length=0.5, m2=2.0))
    node = f'{namespace}/dpend_sim'
    arrays = drawn.wait_for(40)
    rows = rows_through(phases, stamp(arrays[-1].markers[0]))
    first = stamp(arrays[0].markers[0])
    for array in arrays:
        t = stamp(array.markers[0])
        by_id = check_markers(array, rows[round(t, 6)], 'map')
        trail = by_id[markers.TRAIL].points
        # 0.5 s of samples at 100 samples/s once it has had the time, ending at the bob.
        if t > first + 0.6:
            assert 45 <= len(trail) <= 51
        bob2 = by_id[markers.BOB2].pose.position
        assert (trail[-1].x, trail[-1].z) == (bob2.x, bob2.z)
        alphas = [c.a for c in by_id[markers.TRAIL].colors]
        assert alphas == sorted(alphas) and alphas[-1] == 1.0
    # About 30 per second of wall time, whatever the sample rate (a loose bound).
    sent = drawn.sent[5:40]
    rate = (len(sent) - 1) / (sent[-1] - sent[0])
    assert 15.0 < rate < 45.0, rate

    # They follow l1 and m2 at runtime.
    assert all(r.successful for r in set_parameters(ros, node, l1=0.5, m1=3.0))
    wait_until(lambda: math.isclose(
        drawn.messages[-1].markers[markers.BOB1].scale.x, markers.bob_diameter(3.0)),
        what='markers with the new m1')
    count = len(drawn.messages)
    array = drawn.wait_for(count + 3)[-1]
    rows = rows_through(phases, stamp(array.markers[0]))
    row = rows[round(stamp(array.markers[0]), 6)]
    assert row['l1'] == 0.5
    by_id = check_markers(array, row, 'map')
    bob1 = by_id[markers.BOB1].pose.position
    assert math.isclose(math.hypot(bob1.x, bob1.z), 0.5, rel_tol=1e-12)
