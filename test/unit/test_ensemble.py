"""The ensemble core against the scalar core: the same numbers, bit for bit."""

from dpend_ros.core.model import ensemble, ensemble_numba, physics, plant
from dpend_ros.core.model.ensemble import Ensemble, EnsembleParams
from needs import need
import numpy as np
import pytest

LOSSY = physics.Params(m1=1.3, m2=0.7, l1=0.9, l2=1.2, b1=0.05, b2=0.02, cf1=0.1, cf2=0.05)
#: A rigid plant with a motor inertia and the dfki friction shape.
RIGID = plant.load_params('design_C.1/model_1.0', b1=0.01, b2=0.02)


#: Steps of the one-pendulum checks, by integrator.
STEPS = {'rk4': 2000, 'gl4': 500, 'rk4_joint': 1000}


def scalar_run(state, params, dt, n, integrator, tau=None):
    if tau is None:
        step = physics.make_step(integrator, params, dt)
        for _ in range(n):
            state = step(state)
    else:
        step = physics.make_forced_step(integrator, params, dt)
        for _ in range(n):
            state, _work = step(state, *tau)
    return state


def starts(count, params, seed=1):
    rng = np.random.default_rng(seed)
    angles = rng.uniform(-3.0, 3.0, size=(count, 2))
    velocities = rng.uniform(-2.0, 2.0, size=(count, 2))
    return [physics.state_from_omega(*a, *w, params) for a, w in zip(angles, velocities)]


BACKENDS = ['scalar', 'numpy', 'numba']


def need_numba():
    need(ensemble_numba.available(), 'numba is not installed (pip install numba), or '
         'DPEND_ROS_NUMBA=0')


@pytest.fixture(autouse=True)
def _numba_where_asked(request):
    """Need numba in a test of the numba backend: under CI=true it fails without it."""
    callspec = getattr(request.node, 'callspec', None)
    if callspec is not None and callspec.params.get('backend') == 'numba':
        need_numba()


@pytest.mark.parametrize('backend, integrator', [
    ('scalar', 'rk4'), ('scalar', 'gl4'), ('numpy', 'rk4'), ('numpy', 'gl4'),
    ('scalar', 'rk4_joint'), ('numpy', 'rk4_joint'), ('numba', 'rk4')])  # numba: rk4 only
@pytest.mark.parametrize('tau', [None, (0.4, -0.3)])
def test_one_pendulum_is_the_scalar_core_bit_for_bit(backend, integrator, tau):
    params = LOSSY if tau else physics.Params()
    state = physics.state_from_omega(2.0, 2.5, 0.0, 0.0, params)
    one = Ensemble([state], params, 1e-3, integrator, backend=backend)
    # GL4's scalar steps iterate in Python: fewer of them, as a last bit differs at once.
    n = STEPS[integrator]
    for _ in range(n):
        one.step(*(tau or ()))
    expected = scalar_run(state, params, 1e-3, n, integrator, tau)
    assert tuple(one.states[0]) == expected  # exact: == on floats, no tolerance


@pytest.mark.parametrize('backend, integrator', [
    ('scalar', 'rk4'), ('scalar', 'gl4'), ('numpy', 'rk4'), ('numpy', 'gl4'),
    ('scalar', 'rk4_joint'), ('numpy', 'rk4_joint'), ('numba', 'rk4')])
@pytest.mark.parametrize('tau', [None, (0.4, -0.3)])
def test_a_rigid_plant_with_motor_and_atan_friction_is_the_scalar_core_bit_for_bit(
        backend, integrator, tau):
    states = starts(ensemble.SMALL + 3, RIGID)
    crowd = Ensemble(states, RIGID, 2e-3, integrator, backend=backend)
    n = STEPS[integrator] // 2
    for _ in range(n):
        crowd.step(*(tau or ()))
    got = crowd.states
    for k in (0, len(states) - 1):
        assert tuple(got[k]) == scalar_run(states[k], RIGID, 2e-3, n, integrator, tau)


def test_per_pendulum_rigid_plants_share_one_friction_shape():
    plist = [plant.load_params(design) for design in plant.DESIGNS]
    each = EnsembleParams.of(plist)
    states = [starts(1, p, seed=k)[0] for k, p in enumerate(plist)]
    crowd = Ensemble(states, each, 2e-3)
    for _ in range(300):
        crowd.step(0.3, -0.2)
    for k, params in enumerate(plist):
        assert tuple(crowd.states[k]) == scalar_run(states[k], params, 2e-3, 300, 'rk4',
                                                    (0.3, -0.2))
        assert each[k] == params
    with pytest.raises(ValueError, match='share one friction_shape, got atan, tanh'):
        EnsembleParams.of([RIGID, physics.Params()])


@pytest.mark.parametrize('integrator, backend', [
    ('rk4', 'numpy'), ('gl4', 'numpy'), ('rk4_joint', 'numpy'), ('rk4', 'numba')])
def test_every_pendulum_of_a_large_ensemble_is_its_scalar_trajectory(integrator, backend):
    params = physics.Params()
    states = starts(ensemble.SMALL * 3, params)
    crowd = Ensemble(states, params, 2e-3, integrator, backend=backend)
    for _ in range(500):
        crowd.step()
    got = crowd.states
    for k in (0, 17, len(states) - 1):
        assert tuple(got[k]) == scalar_run(states[k], params, 2e-3, 500, integrator)


@pytest.mark.parametrize('integrator', ['rk4', 'rk4_joint'])
def test_per_pendulum_parameters_and_torques(integrator):
    # Friction on some pendulums only (cf2 = 0 on every third): the rows without skip it.
    plist = [physics.Params(m1=1.0 + 0.1 * k, l2=0.5 + 0.05 * k, b1=0.01 * k,
                            cf2=0.02 * (k % 3 != 0)) for k in range(30)]
    each = EnsembleParams.of(plist)
    states = [starts(1, p, seed=k)[0] for k, p in enumerate(plist)]
    tau1 = np.linspace(-1.0, 1.0, 30)
    crowd = Ensemble(states, each, 1e-3, integrator)
    for _ in range(300):
        crowd.step(tau1, 0.2)
    for k in (0, 11, 29):
        expected = scalar_run(states[k], plist[k], 1e-3, 300, integrator, (tau1[k], 0.2))
        assert tuple(crowd.states[k]) == expected
    assert each[3] == plist[3]


@pytest.mark.parametrize('backend', BACKENDS)
def test_new_parameters_keep_angles_and_velocities(backend):
    params = physics.Params()
    states = starts(5, params)
    crowd = Ensemble(states, params, 1e-3, backend=backend)
    before = crowd.omegas()
    crowd.configure(params=physics.Params(m2=3.0, l1=0.5))
    np.testing.assert_allclose(crowd.omegas(), before, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(crowd.angles(), np.array(states)[:, :2])


def test_energy_and_velocities_match_the_scalar_functions():
    params = physics.Params(m1=2.0, l2=0.6)
    states = starts(50, params)
    h = ensemble.hamiltonians(states, params)
    w = ensemble.omegas(np.array(states), params)
    for k in (0, 49):
        assert h[k] == pytest.approx(physics.hamiltonian(states[k], params), rel=1e-14)
        assert tuple(w[k]) == pytest.approx(physics.momentum_to_omega(states[k], params))


@pytest.mark.parametrize('states, message', [
    (np.zeros((3, 3)), r'shape \(N, 4\)'),
    (np.zeros((0, 4)), r'shape \(N, 4\)'),
    (np.full((2, 4), np.nan), 'finite'),
])
def test_bad_states_are_refused(states, message):
    with pytest.raises(ValueError, match=message):
        Ensemble(states, physics.Params(), 1e-3)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match='integrator'):
        Ensemble(np.zeros((2, 4)), physics.Params(), 1e-3, 'euler')
    with pytest.raises(ValueError, match='dt'):
        Ensemble(np.zeros((2, 4)), physics.Params(), 0.0)
    each = EnsembleParams.of([physics.Params()] * 3)
    with pytest.raises(ValueError, match='3 sets of parameters for 2 pendulums'):
        Ensemble(np.zeros((2, 4)), each, 1e-3)
    with pytest.raises(ValueError, match='scalar backend takes shared parameters only'):
        Ensemble(np.zeros((3, 4)), each, 1e-3, backend='scalar')
    with pytest.raises(ValueError, match='backend must be one of'):
        Ensemble(np.zeros((3, 4)), physics.Params(), 1e-3, backend='gpu')
    with pytest.raises(ValueError, match='at least one'):
        EnsembleParams.of([])


def test_gl4_that_cannot_converge_says_so():
    state = physics.state_from_omega(2.0, 2.5, 30.0, -30.0, physics.Params())
    crowd = Ensemble([state] * 30, physics.Params(), 0.5, 'gl4')
    with pytest.raises(physics.ConvergenceError, match='smaller dt'):
        crowd.step()


def test_blocks_join_seamlessly():
    params = LOSSY
    n = ensemble.BLOCK + 5
    rng = np.random.default_rng(3)
    states = ensemble.states_from_omega(rng.uniform(-3, 3, n), rng.uniform(-3, 3, n),
                                        0.0, 0.0, params)
    tau1 = np.linspace(-1.0, 1.0, n)
    crowd = Ensemble(states, params, 1e-3, backend='numpy')
    for _ in range(20):
        crowd.step(tau1, -0.1)
    for k in (0, ensemble.BLOCK - 1, ensemble.BLOCK, n - 1):
        expected = scalar_run(tuple(states[k]), params, 1e-3, 20, 'rk4', (tau1[k], -0.1))
        assert tuple(crowd.states[k]) == expected


def test_numba_takes_torques_per_pendulum_and_refuses_what_it_cannot_do():
    need_numba()
    params = LOSSY
    states = starts(4, params)
    tau1 = np.array([0.1, -0.2, 0.3, 0.0])
    crowd = Ensemble(states, params, 1e-3, backend='numba')
    for _ in range(100):
        crowd.step(tau1, 0.05)
    for k in range(4):
        expected = scalar_run(states[k], params, 1e-3, 100, 'rk4', (tau1[k], 0.05))
        assert tuple(crowd.states[k]) == expected
    with pytest.raises(ValueError, match='rk4 only'):
        Ensemble(states, params, 1e-3, 'gl4', backend='numba')
    with pytest.raises(ValueError, match='numba backend takes shared parameters only'):
        Ensemble(states, EnsembleParams.of([params] * 4), 1e-3, backend='numba')


@pytest.mark.parametrize('backend, integrator', [('numba', 'rk4'), ('numpy', 'rk4'),
                                                 ('scalar', 'gl4'), ('numba', 'rk4_joint'),
                                                 ('numpy', 'rk4_joint')])
def test_each_row_takes_the_scalar_cores_step_of_its_kind(backend, integrator, monkeypatch):
    if backend == 'numba':
        need(ensemble_numba.available(), 'numba is not installed')
    elif backend == 'numpy':
        monkeypatch.setenv(ensemble_numba.SWITCH, '0')
    n = 30
    y = np.array(starts(n, RIGID, seed=4))
    rng = np.random.default_rng(5)
    mode = rng.integers(0, 3, n).astype(np.int8)
    tau1, tau2 = rng.uniform(-2.0, 2.0, n), rng.uniform(-2.0, 2.0, n)
    stepper = ensemble.RowStepper(RIGID, 1e-3, integrator)
    assert stepper.backend == backend
    expected = y.copy()
    for _ in range(20):
        stepper.step(y, mode, tau1, tau2)
    for i in range(n):
        state = tuple(expected[i])
        if mode[i] == 1:
            state = scalar_run(state, RIGID, 1e-3, 20, integrator)
        elif mode[i] == 2:
            state = scalar_run(state, RIGID, 1e-3, 20, integrator, (tau1[i], tau2[i]))
        assert tuple(y[i]) == state, f'row {i} (mode {mode[i]})'
