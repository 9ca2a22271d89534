"""Ghost pendulums over DDS: from the sim, in its markers, and to the view's page."""

import asyncio
import json
import time

import aiohttp

from dpend_ros.ros.topics import ghost_states, markers, phase_state
import numpy as np
from sim_helpers import phase_rows, set_parameters, sim_args, wait_until
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from view_helpers import start_view
from visualization_msgs.msg import MarkerArray


def test_sim_publishes_ghosts_and_draws_them(ros, launch, namespace):
    ghosts = ros.subscribe(Float64MultiArray, f'{namespace}/{ghost_states.TOPIC}')
    # Transient local, as the recorder reads it: whenever the ghosts' reader matched, the
    # phase_state samples of their times are there (a volatile reader may match later).
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state',
                           qos=phase_state.qos())
    drawn = ros.subscribe(MarkerArray, f'{namespace}/{markers.TOPIC}', 10)
    launch('sim', *sim_args(namespace, ghosts=10, ghost_offset=1e-6))
    node = f'{namespace}/dpend_sim'
    messages = ghosts.wait_for(300)
    decoded = [ghost_states.decode(m) for m in messages]
    assert all(len(pairs) == 10 for _t, pairs in decoded)
    rows = {r['t']: r for r in phase_rows(phases.wait_for(300))}
    # Each message belongs to a phase_state sample: its ghosts near the pendulum there.
    t, pairs = decoded[0]
    row = rows[t]
    assert all(abs(phi2 - row['phi2']) < 1e-3 for _phi1, phi2 in pairs)
    assert len({phi2 for _phi1, phi2 in pairs}) == 10
    # Markers draw each ghost's two rods.
    array = drawn.wait_for(5)[-1]
    segments = {m.id: m for m in array.markers}[markers.GHOSTS]
    assert segments.action == segments.ADD and len(segments.points) == 40
    # A reset restarts them; switching them off stops the topic.
    assert ros.call(Trigger, f'{namespace}/reset', Trigger.Request()).success
    assert set_parameters(ros, node, ghosts=0)[0].successful
    off = time.time()

    def samples_past_the_last_ghost():
        last = max(ghost_states.decode(m)[0] for m in ghosts.snapshot())
        return sum(1 for r in phase_rows(phases.snapshot()) if r['t'] > last)

    # The ghosts stop while the sim goes on (a ghost that kept coming would move the mark).
    wait_until(lambda: samples_past_the_last_ghost() >= 50, 60,
               what='50 phase_state samples past the last ghost message')
    # The change takes effect at the end of the burst of steps that the stepping thread
    # was in (a thread woken late by a loaded machine publishes the periods it is behind
    # first): told by when the sim sent them, a loaded test process taking them late.
    assert all(sent < off + 0.5 for sent in ghosts.sent), max(ghosts.sent) - off
    bad = set_parameters(ros, node, ghost_offset=5.0)[0]
    assert not bad.successful and 'ghost_offset' in bad.reason


def test_the_view_sends_the_ghosts_to_the_page(launch, namespace):
    launch('sim', *sim_args(namespace, ghosts=4, publish_clock=False))
    _view, url = start_view(launch, namespace)

    async def ghosts_in_a_frame():
        async with aiohttp.ClientSession() as client:
            async with client.ws_connect(url + 'ws') as ws:
                async for message in ws:
                    data = json.loads(message.data)
                    if data['type'] == 'frame' and data.get('ghosts'):
                        return data['ghosts']
                raise AssertionError(f'the socket closed: code {ws.close_code}, '
                                     f'{ws.exception()!r}')

    ghosts = asyncio.run(asyncio.wait_for(ghosts_in_a_frame(), 30.0))
    assert len(ghosts) == 4 and all(len(g) == 2 for g in ghosts)
    assert np.all(np.isfinite(ghosts))
