"""
Measures of chaos on the ensemble core: flip times, Lyapunov exponents, Poincare sections.

Pure functions, no ROS, no plotting; :mod:`dpend_ros.tools.chaos` is the command line on top.
Angles in rad, velocities in rad/s, momenta in kg m^2/s, times in s, exponents in 1/s.
A "tile" is a block of a grid, the unit of work that is sent to a Dask worker: every
function that takes one depends on nothing but its arguments, so the grid is the same
wherever each tile is computed.
"""

from dataclasses import dataclass
import math

from dpend_ros.core.model import ensemble, physics
from dpend_ros.core.simulation import fields
from dpend_ros.core.validate import check_states
import numpy as np

#: Steps between two removals of the pendulums that have flipped, which then cost nothing.
COMPACT_EVERY = 100


def flip_threshold(params):
    """
    Return the least energy H (J) at which either rod can pass the upright, |phi| = pi.

    With phi2 = pi the potential is least at phi1 = 0, -g ((m1 + m2) l1 - m2 l2); with
    phi1 = pi it is least at phi2 = 0, the opposite. Since T >= 0, a start whose H is
    below the smaller of the two can never flip. For equal masses and lengths this is
    the known bound 2 cos phi1 + cos phi2 > 1.
    """
    barrier = params.g * ((params.m1 + params.m2) * params.l1 - params.m2 * params.l2)
    return -abs(barrier)


def can_flip(phi1, phi2, params):
    """Return a boolean array: True where a start at rest at (phi1, phi2) may flip."""
    return physics.potential_energy(phi1, phi2, params, np) >= flip_threshold(params)


@dataclass(frozen=True)
class FlipTile:
    """
    A block of a flip-time grid: starts at rest at every (phi1[i], phi2[j]).

    :param phi1: upper angles (rad) of the block's columns
    :param phi2: lower angles (rad) of the block's rows
    :param row0: the first row's index in the whole grid (for reassembly)
    """

    phi1: tuple
    phi2: tuple
    row0: int
    params: physics.Params
    dt: float
    t_max: float
    integrator: str = physics.DEFAULT_INTEGRATOR


def flip_times(tile):
    """
    Return the flip times (s) of a :class:`FlipTile`, shape (len(phi2), len(phi1)).

    A flip is the first step after which |phi1| or |phi2| exceeds pi; its time is that
    step's. ``inf`` marks a start that did not flip by t_max, including every start that
    the energy criterion (:func:`can_flip`) rules out, which is not integrated at all.
    """
    phi1, phi2 = np.meshgrid(np.asarray(tile.phi1, float), np.asarray(tile.phi2, float))
    times = np.full(phi1.shape, np.inf)
    candidates = np.flatnonzero(can_flip(phi1, phi2, tile.params))
    # Starting past the upright counts as flipped at once.
    already = (np.abs(phi1.flat[candidates]) > math.pi) | (
        np.abs(phi2.flat[candidates]) > math.pi)
    times.flat[candidates[already]] = 0.0
    candidates = candidates[~already]
    if candidates.size == 0:
        return times
    states = ensemble.states_from_omega(phi1.flat[candidates], phi2.flat[candidates], 0.0,
                                        0.0, tile.params)
    crowd = ensemble.Ensemble(states, tile.params, tile.dt, tile.integrator)
    n_steps = int(math.floor(tile.t_max / tile.dt + 1e-9))
    alive = candidates
    done = np.zeros(len(alive), dtype=bool)
    for n in range(1, n_steps + 1):
        crowd.step()
        flipped = np.any(np.abs(crowd.angles()) > math.pi, axis=1)
        fresh = flipped & ~done
        if fresh.any():
            times.flat[alive[fresh]] = n * tile.dt
            done |= fresh
        if n % COMPACT_EVERY == 0 and done.any():
            keep = ~done
            if not keep.any():
                break
            crowd.set_states(crowd.states[keep])
            alive, done = alive[keep], done[keep]
    return times


def grid_tiles(phi1, phi2, rows_per_tile, make):
    """Split a grid (columns phi1, rows phi2) into tiles of rows: ``make(phi2_rows, row0)``."""
    phi2 = list(phi2)
    return [make(tuple(phi2[r:r + rows_per_tile]), r)
            for r in range(0, len(phi2), rows_per_tile)]


# Lyapunov exponents -----------------------------------------------------------------


@dataclass(frozen=True)
class Lyapunov:
    """
    Largest Lyapunov exponents by Benettin's method, one per start.

    :param exponent: the estimates (1/s), shape (N,)
    :param error: their standard errors (1/s), from batch means of the local exponents
    :param times: the renormalisation times (s), shape (K,)
    :param running: the running estimate at each of them (1/s), shape (N, K)
    """

    exponent: np.ndarray
    error: np.ndarray
    times: np.ndarray
    running: np.ndarray


#: Batches for the error estimate; the first tenth of the run is left out as transient.
BATCHES = 10


def renormalisations(dt, t_total, renorm):
    """
    Return (steps per renormalisation, renormalisations) of a Benettin run.

    :raises ValueError: for a renormalisation shorter than dt (s), or a run (s) too short
        for the error estimate
    """
    every = int(round(renorm / dt))
    if every < 1:
        raise ValueError(f'renorm ({renorm} s) must be at least dt ({dt} s)')
    count = int(t_total / (every * dt) + 1e-9)
    if count < 2 * BATCHES:
        raise ValueError(f't_total ({t_total} s) must cover at least {2 * BATCHES} '
                         f'renormalisations of {every * dt} s')
    return every, count


def lyapunov(starts, params, dt, t_total, renorm=0.1, d0=1e-8,
             integrator=physics.DEFAULT_INTEGRATOR, progress=None):
    """
    Estimate the largest Lyapunov exponent of each start (Benettin et al. 1980).

    Each start is integrated beside a copy displaced by d0 in phase space (the norm of
    (phi1, phi2, p1, p2)); every ``renorm`` s the copy is pulled back to distance d0
    along the current separation, and the logarithms of the stretches are summed.

    :param starts: canonical states, shape (N, 4)
    :param t_total: integration time (s), at least BATCHES renormalisations
    :param progress: called with the fraction done (0 to 1) after each renormalisation
    :raises ValueError: for a run too short or a renormalisation shorter than dt
    """
    starts = check_states(starts)
    every, count = renormalisations(dt, t_total, renorm)
    n = len(starts)
    direction = np.full(4, 0.5)  # a unit vector along every coordinate
    crowd = ensemble.Ensemble(np.vstack([starts, starts + d0 * direction]), params, dt,
                              integrator)
    local = np.empty((n, count))
    for k in range(count):
        for _ in range(every):
            crowd.step()
        states = crowd.states
        separation = states[n:] - states[:n]
        d = np.linalg.norm(separation, axis=1)
        local[:, k] = np.log(d / d0) / (every * dt)
        states[n:] = states[:n] + separation * (d0 / d)[:, None]
        crowd.set_states(states)
        if progress is not None:
            progress((k + 1) / count)
    times = (np.arange(count) + 1) * every * dt
    running = np.cumsum(local, axis=1) / np.arange(1, count + 1)
    settled = local[:, count // 10:]
    batches = np.array_split(settled, BATCHES, axis=1)
    means = np.stack([b.mean(axis=1) for b in batches], axis=1)
    error = means.std(axis=1, ddof=1) / math.sqrt(BATCHES)
    return Lyapunov(running[:, -1], error, times, running)


@dataclass(frozen=True)
class LyapunovTile:
    """A block of a Lyapunov-exponent grid of starts at rest, as :class:`FlipTile`."""

    phi1: tuple
    phi2: tuple
    row0: int
    params: physics.Params
    dt: float
    t_total: float
    renorm: float = 0.1
    integrator: str = physics.DEFAULT_INTEGRATOR


def lyapunov_tile(tile):
    """Return the exponents (1/s) of a :class:`LyapunovTile`, shape (rows, columns)."""
    phi1, phi2 = np.meshgrid(np.asarray(tile.phi1, float), np.asarray(tile.phi2, float))
    starts = ensemble.states_from_omega(phi1.ravel(), phi2.ravel(), 0.0, 0.0, tile.params)
    result = lyapunov(starts, tile.params, tile.dt, tile.t_total, tile.renorm,
                      integrator=tile.integrator)
    return result.exponent.reshape(phi1.shape)


# Poincare sections ------------------------------------------------------------------


def _hermite(y0, y1, f0, f1, h, theta):
    """Cubic Hermite interpolation at theta in [0, 1] (arrays broadcast along axis 0)."""
    t2 = theta * theta
    t3 = t2 * theta
    return ((2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + theta) * h * f0
            + (-2 * t3 + 3 * t2) * y1 + (t3 - t2) * h * f1)


def _hermite_slope(y0, y1, f0, f1, h, theta):
    t2 = theta * theta
    return ((6 * t2 - 6 * theta) * y0 + (3 * t2 - 4 * theta + 1) * h * f0
            + (-6 * t2 + 6 * theta) * y1 + (3 * t2 - 2 * theta) * h * f1) / h


def crossings(t0, y0, f0, t1, y1, f1):
    """
    Return the section points phi1 = 0 (mod 2 pi), omega1 > 0, between two states.

    Each argument is an array with one row per interval: times t (s), states y (K, 4)
    and their time derivatives f (K, 4) at both ends. Where phi1 passes a multiple of
    2 pi upwards, the crossing is found on the cubic Hermite interpolant of the two ends
    (its error is of order h^4, as RK4's), by Newton's method from the linear guess.

    :returns: (rows (M,), times (M,), states (M, 4)): the index of the interval each
        crossing lies in, its time (s) and its state, in the order of the rows
    """
    n0 = np.floor(y0[:, 0] / (2 * math.pi))
    n1 = np.floor(y1[:, 0] / (2 * math.pi))
    rows = np.flatnonzero(n1 > n0)
    if rows.size == 0:
        return rows, np.empty(0), np.empty((0, 4))
    target = n1[rows] * 2 * math.pi
    a, b = y0[rows], y1[rows]
    fa, fb = f0[rows], f1[rows]
    h = (t1 - t0)[rows]
    theta = np.clip((target - a[:, 0]) / (b[:, 0] - a[:, 0]), 0.0, 1.0)
    for _ in range(20):
        value = _hermite(a[:, 0], b[:, 0], fa[:, 0], fb[:, 0], h, theta) - target
        slope = _hermite_slope(a[:, 0], b[:, 0], fa[:, 0], fb[:, 0], h, theta) * h
        theta = np.clip(theta - value / np.where(slope == 0.0, 1.0, slope), 0.0, 1.0)
    points = _hermite(a, b, fa, fb, h[:, None], theta[:, None])
    upward = _hermite_slope(a[:, 0], b[:, 0], fa[:, 0], fb[:, 0], h, theta) > 0.0
    points[:, 0] = target  # exactly on the section
    return rows[upward], (t0[rows] + theta * h)[upward], points[upward]


def section_of_starts(starts, params, dt, t_total, integrator=physics.DEFAULT_INTEGRATOR,
                      progress=None):
    """
    Integrate each start and return its Poincare section crossings, step by step.

    :param starts: canonical states, shape (N, 4)
    :returns: a list of N arrays of section states (M_k, 4) in crossing order
    """
    starts = check_states(starts)
    f = ensemble.make_vector_field(params)
    crowd = ensemble.Ensemble(starts, params, dt, integrator)
    n = len(starts)
    found = [[] for _ in range(n)]
    before = crowd.states
    turn_before = np.floor(before[:, 0] / (2 * math.pi))  # turns of phi1, carried over
    steps = int(t_total / dt + 1e-9)
    for k in range(1, steps + 1):
        crowd.step()
        after = crowd.states
        turn_after = np.floor(after[:, 0] / (2 * math.pi))
        turned = np.flatnonzero(turn_after > turn_before)
        if turned.size:
            y0, y1 = before[turned], after[turned]
            f0 = np.stack(f(*y0.T), axis=1)
            f1 = np.stack(f(*y1.T), axis=1)
            t = np.full(turned.size, (k - 1) * dt)
            rows, _times, points = crossings(t, y0, f0, t + dt, y1, f1)
            for row, point in zip(turned[rows], points):
                found[row].append(point)
        before, turn_before = after, turn_after
        if progress is not None and k % 1000 == 0:
            progress(k / steps)
    return [np.array(points).reshape(-1, 4) for points in found]


def section_of_samples(rows):
    """
    Return the Poincare section crossings of a recorded run (recorder CSV rows).

    :param rows: dicts with the phase_state fields (as floats), in time order
    :returns: section states (M, 4)

    Consecutive samples of one episode with the same parameters are interpolated with
    the vector field they were integrated under: its torques (held from each sample to
    the next) and losses included.
    """
    found = []
    for a, b in zip(rows, rows[1:]):
        if a['episode'] != b['episode'] or b['t'] <= a['t']:
            continue
        y0 = np.array([[a['phi1'], a['phi2'], a['p1'], a['p2']]])
        y1 = np.array([[b['phi1'], b['phi2'], b['p1'], b['p2']]])
        if math.floor(y1[0, 0] / (2 * math.pi)) <= math.floor(y0[0, 0] / (2 * math.pi)):
            continue
        params = fields.row_params(a)
        if params != fields.row_params(b):
            continue
        f = physics.make_forced_vector_field(params)
        f0 = np.array([f(*y0[0], a['tau1'], a['tau2'])[:4]])
        f1 = np.array([f(*y1[0], a['tau1'], a['tau2'])[:4]])
        _rows, _times, points = crossings(np.array([a['t']]), y0, f0, np.array([b['t']]),
                                          y1, f1)
        found.extend(points)
    return np.array(found).reshape(-1, 4)


def starts_at_energy(energy, phi2, params, p2=0.0):
    """
    Return starts on the section (phi1 = 0, omega1 > 0) with H = ``energy`` (J).

    For each lower angle phi2 (rad) and momentum p2 (kg m^2/s), p1 is the root of the
    quadratic H(p1) = energy with omega1 = dH/dp1 > 0. Points the energy cannot reach
    are left out.

    :returns: canonical states, shape (M, 4)
    """
    phi2 = np.atleast_1d(np.asarray(phi2, dtype=float))
    p2 = np.broadcast_to(np.asarray(p2, dtype=float), phi2.shape)
    # T = 1/2 (a p1^2 + 2 b p1 p2 + cc p2^2): the inverse mass matrix's entries are
    # the angular velocities of unit momenta.
    zero, one = np.zeros_like(phi2), np.ones_like(phi2)
    a, b = physics.momentum_to_omega((zero, phi2, one, zero), params, np)
    _b, cc = physics.momentum_to_omega((zero, phi2, zero, one), params, np)
    potential = physics.potential_energy(0.0, phi2, params, np)
    disc = (b * p2) ** 2 - a * (cc * p2 * p2 + 2.0 * (potential - energy))
    ok = disc >= 0.0
    p1 = (-b * p2 + np.sqrt(np.where(ok, disc, 0.0))) / a  # omega1 = a p1 + b p2 > 0
    return np.stack([np.zeros(ok.sum()), phi2[ok], p1[ok], p2[ok]], axis=1)


def section_span(energy, params, count):
    """
    Return ``count`` lower angles phi2 (rad) spread over those the section reaches at H.

    On the section phi1 = 0 with p2 = 0, a start exists where the potential is below
    ``energy`` (J); the spread stays 5 % inside that interval's ends.
    """
    phi2 = np.linspace(-math.pi, math.pi, 4001)
    reachable = phi2[physics.potential_energy(0.0, phi2, params, np) < energy]
    if reachable.size == 0:
        return np.empty(0)
    low, high = reachable[0], reachable[-1]
    margin = 0.05 * (high - low)
    return np.linspace(low + margin, high - margin, count)


def correlation_dimension(points, low=0.02, high=0.1):
    """
    Estimate the correlation dimension of a 2-D point set (Grassberger-Procaccia).

    The slope of log C(r) between r = low and r = high times the set's diameter, where
    C(r) is the fraction of pairs closer than r: about 1 for points on a curve, about 2
    for points filling an area.
    """
    points = np.asarray(points, dtype=float)
    points = (points - points.mean(axis=0)) / points.std(axis=0)
    diff = points[:, None, :] - points[None, :, :]
    dist = np.sqrt((diff ** 2).sum(axis=2))[np.triu_indices(len(points), 1)]
    size = dist.max()
    r = np.array([low, high]) * size
    fraction = np.array([(dist < x).mean() for x in r])
    return float(np.diff(np.log(fraction))[0] / np.diff(np.log(r))[0])


# Divergence of nearby copies --------------------------------------------------------


@dataclass(frozen=True)
class Divergence:
    """
    Separation of copies of a start against time, and the exponent it gives.

    :param times: sample times (s), shape (K,)
    :param separations: phase-space distance of each copy from the start, shape (C, K)
    :param slope: least-squares slope of the mean log separation in the fit window (1/s)
    :param intercept: the fitted line's log separation at t = 0
    :param window: (t_from, t_to) of that window (s)
    """

    times: np.ndarray
    separations: np.ndarray
    slope: float
    intercept: float
    window: tuple


def divergence(start, params, dt, t_total, epsilon=1e-9, copies=10, every=10,
               ceiling=1e-2, integrator=physics.DEFAULT_INTEGRATOR, seed=0):
    """
    Integrate ``copies`` copies of ``start`` displaced by ``epsilon`` and fit the growth.

    Each copy is displaced by epsilon (in the norm of (phi1, phi2, p1, p2)) in a random
    direction (seeded). The fit is over the times after the first tenth of the run
    while the mean separation is between 100 epsilon and ``ceiling``, before it
    saturates at the size of the phase space.

    :raises ValueError: when no stretch of the run fits between those bounds
    """
    start = np.asarray(start, dtype=float)
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(copies, 4))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    states = np.vstack([start[None, :], start + epsilon * directions])
    crowd = ensemble.Ensemble(states, params, dt, integrator)
    samples = int(t_total / (every * dt) + 1e-9)
    times = (np.arange(samples + 1)) * every * dt
    separations = np.empty((copies, samples + 1))
    separations[:, 0] = epsilon
    for k in range(1, samples + 1):
        for _ in range(every):
            crowd.step()
        now = crowd.states
        separations[:, k] = np.linalg.norm(now[1:] - now[0], axis=1)
    mean_log = np.log(separations).mean(axis=0)
    inside = ((times > 0.1 * t_total) & (mean_log > math.log(100 * epsilon))
              & (mean_log < math.log(ceiling)))
    if inside.sum() < 3:
        raise ValueError('the separation never grew from 100 epsilon to the ceiling in the '
                         'run: try a longer --t-max or a chaotic start')
    # The window ends where the separation first reaches the ceiling.
    last = np.flatnonzero(mean_log >= math.log(ceiling))
    if last.size:
        inside &= times < times[last[0]]
    slope, intercept = np.polyfit(times[inside], mean_log[inside], 1)
    return Divergence(times, separations, float(slope), float(intercept),
                      (float(times[inside][0]), float(times[inside][-1])))
