"""core.simulation.config: any values a parameter can take are applied or refused, soundly."""

import math

from dpend_ros.core.model import physics
from dpend_ros.core.simulation.config import DEFAULT_VALUES, SimConfig
from dpend_ros.core.simulation.realtime import RealTimeLoop
from dpend_ros.core.simulation.simulation import InitialConditions, Simulation
from hypothesis import given, HealthCheck, settings, strategies as st
import pytest


#: Anything a double parameter can be set to over ROS, and then some.
ANY_FLOAT = st.one_of(st.floats(), st.floats(-2.0, 2.0), st.floats(1e-6, 0.2),
                      st.sampled_from([0.0, -0.0, 1e308, -1e308, 5e-324, 0.1, 1000.0]))
ANY_VALUE = st.one_of(ANY_FLOAT, st.integers(-10 ** 6, 10 ** 6), st.booleans(),
                      st.text(max_size=8), st.lists(ANY_FLOAT, max_size=3))


@st.composite
def changes(draw):
    names = draw(st.lists(st.sampled_from(sorted(DEFAULT_VALUES)), min_size=1, max_size=4,
                          unique=True))
    picked = {}
    for name in names:
        default = DEFAULT_VALUES[name]
        if isinstance(default, float):
            picked[name] = draw(ANY_FLOAT)
        elif name == 'integrator':
            picked[name] = draw(st.sampled_from(['rk4', 'gl4', 'euler', '']))
        elif name == 'max_effort':
            picked[name] = draw(st.lists(ANY_FLOAT, max_size=3))
        elif name == 'ghosts':
            picked[name] = draw(st.integers(-2, 3))
        else:
            picked[name] = draw(ANY_VALUE)
    return picked


def advance_soundly(config, seconds=0.05):
    """Step the configured sim as the loop does; return the samples it would publish."""
    sim = Simulation(config.params, config.initial, config.dt, config.publish_rate,
                     config.integrator, config.max_effort, config.command_timeout)
    sim.set_ghosts(config.ghosts, config.ghost_offset)
    published = [sim.sample()]
    try:
        published += sim.advance(seconds, 2000)
    except ArithmeticError as error:  # the loop stalls here, publishing only these
        published += error.samples
        assert all(map(math.isfinite, sim.state)), 'the state kept is the last sound one'
    return published


@pytest.mark.full
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(changes())
def test_any_values_are_applied_soundly_or_refused_with_a_reason(picked):
    values = dict(DEFAULT_VALUES, **picked)
    try:
        config = SimConfig.from_values(values)
    except ValueError as error:
        reason = str(error)
        assert reason and any(name in reason for name in picked), reason
        return
    for sample in advance_soundly(config):
        assert all(map(math.isfinite, sample.state + sample.omega + sample.tau))
        assert math.isfinite(sample.hamiltonian) and math.isfinite(sample.work)
        assert all(map(math.isfinite, (v for ghost in sample.ghosts for v in ghost)))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.one_of(ANY_FLOAT, st.integers(-10 ** 30, 10 ** 30)), max_size=4))
def test_any_effort_command_is_clamped_to_finite_torques(data):
    """What parse_effort lets through (two finite numbers) is clamped; nothing else is."""
    sim = Simulation(physics.Params(), InitialConditions(), max_effort=(3.0, 0.0))
    loop = RealTimeLoop(sim, 0.0, lambda _s: None, lambda *_a: None)
    if len(data) != 2 or not all(math.isfinite(float(v)) for v in data):
        return  # refused before it reaches the core (tested with the message, in ros/)
    command = loop.effort(tuple(data))
    assert all(map(math.isfinite, command.tau))
    assert abs(command.tau[0]) <= 3.0 and command.tau[1] == 0.0
    assert command.clamped == (command.tau != command.received)


@pytest.mark.parametrize('omega', [1e155, -1e160, 9.480751908109177e+153])
def test_initial_velocities_beyond_the_finite_momenta_are_refused(omega):
    with pytest.raises(ValueError, match='give momenta or an energy beyond the finite numbers'):
        SimConfig.from_values(dict(DEFAULT_VALUES, initial_omega1=omega))
