"""Ghost pendulums: in the simulation, and over DDS from the sim and the view."""

import asyncio
import json
import math

import aiohttp
from dpend_ros import ensemble_numba, ghost_states, markers, physics
from dpend_ros.simulation import InitialConditions, Simulation
import numpy as np
import pytest
from sim_helpers import phase_rows, set_parameters, sim_args
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from view_helpers import start_view
from visualization_msgs.msg import MarkerArray

START = InitialConditions(2.0, 2.5, 0.0, 0.0)
LOSSY = physics.Params(b1=0.05, cf2=0.02)


def run(sim, seconds):
    samples = []
    while sim.time < seconds - 1e-12:
        samples += sim.advance(seconds, 10 ** 6)
    return samples


@pytest.mark.parametrize('numba', ['1', '0'])
@pytest.mark.parametrize('integrator', ['rk4', 'gl4'])
def test_a_ghost_at_no_offset_is_the_pendulum_bit_for_bit(integrator, numba, monkeypatch):
    monkeypatch.setenv(ensemble_numba.SWITCH, numba)
    sim = Simulation(LOSSY, START, integrator=integrator, command_timeout=0.0)
    sim.set_ghosts(3, 0.0)
    sim.set_effort((0.5, -0.2))
    run(sim, 1.0)
    sim.set_params(physics.Params(m2=2.0, l1=0.8, b2=0.01))
    run(sim, 2.0)
    sim.set_effort((0.0, 0.0))  # back to the free step
    samples = run(sim, 3.0)
    sim.retime(5e-4, 200.0)
    samples += run(sim, 3.5)
    for sample in samples:
        assert all(g == sample.state[:2] for g in sample.ghosts)
    assert all(tuple(g) == sim.state for g in sim.ghost_states())
    # Reset restarts them from the initial conditions too.
    first = sim.reset()
    assert all(g == first.state[:2] for g in first.ghosts)


def test_ghosts_follow_their_own_trajectories_and_separate():
    offset = 1e-6
    sim = Simulation(physics.Params(), START)
    sim.set_ghosts(10, offset)
    samples = run(sim, 8.0)
    params = physics.Params()
    step = physics.make_rk4_step(params, 1e-3)
    ghost = physics.state_from_omega(2.0, 2.5 + 4 * offset, 0.0, 0.0, params)
    for _ in range(round(8.0 / 1e-3)):
        ghost = step(ghost)
    assert tuple(sim.ghost_states()[3]) == ghost  # ghost 4 is its own scalar run
    first, last = samples[0], samples[-1]
    spread = [max(abs(g[1] - s.state[1]) for g in s.ghosts) for s in (first, last)]
    assert spread[0] < 2e-5 and spread[1] > 1e-2  # a micro-radian grows past 0.01 rad


@pytest.mark.parametrize('count, offset, message', [
    (-1, 1e-6, 'ghosts must be a whole number from 0 to 1000'),
    (1001, 1e-6, 'ghosts must be a whole number'),
    (2, math.nan, 'ghost_offset must be a finite number'),
    (2, 2.0, 'within [-1, 1] rad'),
])
def test_bad_ghost_settings_are_refused(count, offset, message):
    sim = Simulation(physics.Params(), START)
    with pytest.raises(ValueError, match=message.replace('[', r'\[')):
        sim.set_ghosts(count, offset)


def test_sim_publishes_ghosts_and_draws_them(ros, launch, namespace):
    ghosts = ros.subscribe(Float64MultiArray, f'{namespace}/{ghost_states.TOPIC}')
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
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
    count = len(ghosts.messages)
    phases.wait_for(len(phases.messages) + 50)
    assert len(ghosts.messages) <= count + 1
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

    ghosts = asyncio.run(asyncio.wait_for(ghosts_in_a_frame(), 30.0))
    assert len(ghosts) == 4 and all(len(g) == 2 for g in ghosts)
    assert np.all(np.isfinite(ghosts))
