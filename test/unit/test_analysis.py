"""dpend_ros.core.chaos.analysis: against the scalar core and against known behaviour."""

import math

from dpend_ros.core.chaos import analysis
from dpend_ros.core.model import ensemble, physics
import numpy as np
import pytest
from recordings import recorded_rows

PARAMS = physics.Params()
CHAOTIC = physics.state_from_omega(2.0, 2.5, 0.0, 0.0, PARAMS)
REGULAR = physics.state_from_omega(0.1, 0.1, 0.0, 0.0, PARAMS)


def scalar_flip_time(phi1, phi2, dt, t_max):
    state = physics.state_from_omega(phi1, phi2, 0.0, 0.0, PARAMS)
    step = physics.make_rk4_step(PARAMS, dt)
    for n in range(1, int(round(t_max / dt)) + 1):
        state = step(state)
        if abs(state[0]) > math.pi or abs(state[1]) > math.pi:
            return n * dt
    return math.inf


@pytest.mark.full
def test_flip_times_are_the_scalar_cores():
    phi1 = np.linspace(-3.0, 3.0, 9)
    phi2 = np.linspace(-3.0, 3.0, 7)
    tile = analysis.FlipTile(tuple(phi1), tuple(phi2), 0, PARAMS, 0.01, 8.0)
    times = analysis.flip_times(tile)
    for i, a in enumerate(phi2):
        for j, b in enumerate(phi1):
            assert times[i, j] == scalar_flip_time(b, a, 0.01, 8.0), (b, a)
    assert np.isfinite(times).sum() > 10 and np.isinf(times).sum() > 10


def test_the_energy_criterion_only_skips_starts_that_cannot_flip():
    # For equal masses and lengths it is the known 2 cos phi1 + cos phi2 > 1.
    rng = np.random.default_rng(5)
    phi1, phi2 = rng.uniform(-3.0, 3.0, (2, 2000))
    np.testing.assert_array_equal(analysis.can_flip(phi1, phi2, PARAMS),
                                  2 * np.cos(phi1) + np.cos(phi2) <= 1)
    # Starts just inside the bound, integrated anyway, never flip.
    excluded = ~analysis.can_flip(phi1, phi2, PARAMS)
    for b, a in list(zip(phi1[excluded], phi2[excluded]))[:5]:
        assert scalar_flip_time(b, a, 0.01, 20.0) == math.inf


@pytest.mark.full
def test_lyapunov_regular_chaotic_and_independent_of_dt():
    regular = analysis.lyapunov(np.array([REGULAR]), PARAMS, 0.01, 200.0)
    assert abs(regular.exponent[0]) < 0.05
    coarse = analysis.lyapunov(np.array([CHAOTIC]), PARAMS, 0.01, 200.0)
    fine = analysis.lyapunov(np.array([CHAOTIC]), PARAMS, 0.005, 200.0)
    assert coarse.exponent[0] > 0.5 and fine.exponent[0] > 0.5
    # Halving dt moves the estimate by less than the two stated errors together.
    assert abs(coarse.exponent[0] - fine.exponent[0]) <= coarse.error[0] + fine.error[0]
    assert coarse.running.shape == (1, len(coarse.times))


def test_lyapunov_map_is_each_starts_own_estimate():
    tile = analysis.LyapunovTile((0.3, 2.0), (0.3, 2.5), 0, PARAMS, 0.01, 30.0)
    grid = analysis.lyapunov_tile(tile)
    for i, a in enumerate((0.3, 2.5)):
        for j, b in enumerate((0.3, 2.0)):
            one = analysis.lyapunov(np.array([physics.state_from_omega(b, a, 0, 0, PARAMS)]),
                                    PARAMS, 0.01, 30.0)
            assert grid[i, j] == one.exponent[0]


def test_divergence_slope_agrees_with_the_lyapunov_exponent():
    result = analysis.divergence(np.array(CHAOTIC), PARAMS, 0.01, 30.0)
    exponent = analysis.lyapunov(np.array([CHAOTIC]), PARAMS, 0.01, 200.0).exponent[0]
    assert result.slope == pytest.approx(exponent, rel=0.3)
    assert result.separations.shape == (10, len(result.times))
    with pytest.raises(ValueError, match='never grew'):
        analysis.divergence(np.array(REGULAR), PARAMS, 0.01, 10.0)


@pytest.mark.full
def test_poincare_regular_curve_and_chaotic_area():
    starts = np.array([physics.state_from_omega(0.5, 0.5, 0, 0, PARAMS), CHAOTIC])
    regular, chaotic = analysis.section_of_starts(starts, PARAMS, 0.01, 1200.0)
    assert len(regular) > 300 and len(chaotic) > 300
    assert np.all(regular[:, 0] % (2 * math.pi) == 0.0)
    assert analysis.correlation_dimension(regular[:, [1, 3]]) < 1.3  # a closed curve
    assert analysis.correlation_dimension(chaotic[:, [1, 3]]) > 1.6  # an area


def test_crossings_are_interpolated_to_fourth_order():
    start = (2.0, 2.5, 0.0, 0.0)
    exact = analysis.section_of_samples(recorded_rows(start, 1, 4000))
    errors = []
    for every in (10, 20):
        points = analysis.section_of_samples(recorded_rows(start, every, 4000))
        assert len(points) == len(exact)
        errors.append(np.max(np.abs(points[:, 1:] - exact[:, 1:])))
    # Halving the spacing cuts the error by about 2^4; the nearest sample is far worse.
    assert errors[1] / errors[0] > 8.0, errors
    rows = recorded_rows(start, 10, 4000)
    nearest = min(rows, key=lambda r: abs(math.remainder(r['phi1'], 2 * math.pi)))
    assert errors[0] * 100 < abs(nearest['phi2'] - exact[0, 1]) + abs(nearest['p2'] - exact[0, 3])


def test_starts_at_energy_lie_on_the_section_at_that_energy():
    energy = physics.hamiltonian(physics.state_from_omega(1.0, 1.0, 0, 0, PARAMS), PARAMS)
    starts = analysis.starts_at_energy(energy, analysis.section_span(energy, PARAMS, 6),
                                       PARAMS)
    assert len(starts) == 6
    np.testing.assert_allclose(ensemble.hamiltonians(starts, PARAMS), energy, rtol=1e-12)
    assert np.all(ensemble.omegas(starts, PARAMS)[:, 0] > 0)


# The command --------------------------------------------------------------------------
