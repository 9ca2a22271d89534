"""
Every validator of dpend_ros, in one module, as scipy's ``integrate/_ivp/common.py``.

Each ``check_*`` returns the value in its canonical type (float, tuple) or raises
ValueError with a message that names the quantity, its unit and the bad value, so that a
node can hand the message to the user as it is (a refused ``ros2 param set`` prints it).
This module imports only numpy and the standard library: physics, the simulation, the
real-time loop, the controllers, the nodes and the web view all validate here.
"""

import math
import numbers

import numpy as np

#: Ghost pendulums at most (each is a row of the ensemble core's arrays).
MAX_GHOSTS = 1000
#: The step dt (s) and the publish rate (Hz) that the schedule is computed soundly within.
DT_RANGE = (1e-9, 0.1)
PUBLISH_RATE_RANGE = (1e-3, 1e4)


def _is_real(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_finite(name, value, unit=''):
    """Return ``value`` as a float if it is a finite real number."""
    if not (_is_real(value) and math.isfinite(value)):
        raise ValueError(f'{name} must be a finite number{_unit(unit)}, got {value!r}')
    return float(value)


def check_positive(name, value, unit=''):
    """Return ``value`` as a float if it is finite and > 0."""
    if not (_is_real(value) and math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a finite number > 0{_unit(unit)}, got {value!r}')
    return float(value)


def check_nonnegative(name, value, unit=''):
    """Return ``value`` as a float if it is finite and >= 0."""
    if not (_is_real(value) and math.isfinite(value) and value >= 0.0):
        raise ValueError(f'{name} must be a finite number >= 0{_unit(unit)}, got {value!r}')
    return float(value)


def check_within(name, value, low, high, unit=''):
    """Return ``value`` as a float if it is finite and within [low, high]."""
    if not (_is_real(value) and math.isfinite(value) and low <= value <= high):
        raise ValueError(f'{name} must be a finite number within [{low:g}, {high:g}]'
                         f'{_unit(unit)}, got {value!r}')
    return float(value)


def check_integer_within(name, value, low, high):
    """Return ``value`` as an int if it is a whole number (not a bool) within [low, high]."""
    if not (isinstance(value, numbers.Integral) and not isinstance(value, bool)
            and low <= value <= high):
        raise ValueError(f'{name} must be a whole number within [{low}, {high}], '
                         f'got {value!r}')
    return int(value)


def check_factor(name, value, high):
    """Return ``value`` as a float if it is a number within (0, high]: a gain or a filter's."""
    if not (_is_real(value) and 0.0 < value <= high):
        raise ValueError(f'{name} must be within (0, {high:g}], got {value!r}')
    return float(value)


def check_choice(name, value, choices):
    """Return ``value`` if it is one of ``choices``, a sequence of names in display order."""
    if not (isinstance(value, str) and value in choices):
        raise ValueError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
    return value


def check_nonnegative_list(name, values, count, unit, meaning):
    """
    Return ``values`` as a tuple of ``count`` finite floats >= 0.

    :param meaning: how the entries read, such as ``'[tau1_max, tau2_max]'``
    """
    # Any sequence: a float64[] parameter arrives as array('d'), numpy gives ndarrays.
    sequence = hasattr(values, '__len__') and not isinstance(values, (str, bytes, dict))
    values = tuple(values) if sequence else (values,)
    if len(values) != count or not all(
            _is_real(v) and math.isfinite(v) and v >= 0.0 for v in values):
        words = {2: 'two', 4: 'four'}.get(count, str(count))
        raise ValueError(f'{name} must be {words} finite numbers >= 0{_unit(unit)} '
                         f'{meaning}, got {list(values)!r}')
    return tuple(float(v) for v in values)


def _unit(unit):
    return f' {unit}' if unit else ''


# The state and the step ------------------------------------------------------------------

def check_state(state):
    """Return a canonical state (phi1, phi2 in rad; p1, p2 in kg m^2/s) as 4 floats."""
    if len(state) != 4:
        raise ValueError(f'state must have 4 entries (phi1, phi2, p1, p2), got {len(state)}')
    return tuple(check_finite(name, value) for name, value in
                 zip(('phi1', 'phi2', 'p1', 'p2'), state))


def check_states(states, count=None):
    """
    Return canonical states as a float (N, 4) array if finite (rad, kg m^2/s).

    :param count: the N that per-pendulum parameters need, or None
    """
    states = np.asarray(states, dtype=float)
    if states.ndim != 2 or states.shape[1] != 4 or states.shape[0] == 0:
        raise ValueError(f'states must have shape (N, 4) with N >= 1, got {states.shape}')
    if not np.all(np.isfinite(states)):
        raise ValueError('states must be finite')
    if count is not None and count != len(states):
        raise ValueError(f'{count} sets of parameters for {len(states)} pendulums')
    return states


def check_dt(dt):
    """Return a step dt (s) as a float if it is finite and > 0 (the sim's: check_sim_dt)."""
    return check_positive('dt', dt, 's')


def check_sim_dt(dt):
    """Return the sim's step dt (s) as a float if it is > 0 and within DT_RANGE."""
    return check_within('dt', check_dt(dt), *DT_RANGE, 's')


def check_publish_rate(publish_rate, dt):
    """Return publish_rate (Hz) as a float if it is > 0 and at most one sample per step."""
    if not (_is_real(publish_rate) and math.isfinite(publish_rate) and publish_rate > 0.0):
        raise ValueError(f'publish_rate must be a finite number > 0 Hz, got {publish_rate!r}')
    check_within('publish_rate', publish_rate, *PUBLISH_RATE_RANGE, 'Hz')
    if publish_rate * dt < 1e-12:
        raise ValueError(f'publish_rate {publish_rate!r} Hz at dt = {dt!r} s is a sample '
                         'every more than 1e12 steps')
    if publish_rate * dt > 1.0 + 1e-12:
        raise ValueError(
            f'publish_rate {publish_rate!r} Hz exceeds one sample per step, '
            f'1/dt = {1.0 / dt!r} Hz')
    return float(publish_rate)


# Commands --------------------------------------------------------------------------------

#: Seeds are within [0, MAX_SEED]: a ROS integer parameter's range, and numpy's.
MAX_SEED = 2 ** 31 - 1
#: The longest measurement delay, s.
MAX_MEASUREMENT_DELAY = 10.0


def check_seed(name, seed):
    """Return ``seed`` as an int if it is a whole number within [0, MAX_SEED]."""
    return check_integer_within(name, seed, 0, MAX_SEED)


def check_measurement_delay(delay):
    """Return measurement_delay (s) as a float within [0, MAX_MEASUREMENT_DELAY]."""
    return check_within('measurement_delay', delay, 0.0, MAX_MEASUREMENT_DELAY, 's')


def check_max_effort(max_effort):
    """Return the torque limits (N m) [tau1_max, tau2_max] as a pair of floats >= 0."""
    return check_nonnegative_list('max_effort', max_effort, 2, 'N m', '[tau1_max, tau2_max]')


def check_command_timeout(timeout):
    """Return command_timeout (s) as a float if finite and >= 0 (0 = hold forever)."""
    return check_nonnegative('command_timeout', timeout, 's')


# Pacing ----------------------------------------------------------------------------------

def check_real_time_factor(value):
    """Return real_time_factor as a float if finite and >= 0 (0 = as fast as possible)."""
    return check_nonnegative('real_time_factor', value)


def check_lockstep_timeout(value):
    """Return lockstep_timeout (s of wall time) as a float if finite and > 0."""
    return check_positive('lockstep_timeout', value, 's')


# Ghosts and display ----------------------------------------------------------------------

def check_ghosts(count):
    """Return the number of ghost pendulums as an int if it is within [0, MAX_GHOSTS]."""
    return check_integer_within('ghosts', count, 0, MAX_GHOSTS)


def check_ghost_offset(offset):
    """Return ghost_offset (rad) as a float if finite and |offset| <= 1 rad."""
    return check_within('ghost_offset', offset, -1.0, 1.0, 'rad')


def check_trail_length(value):
    """Return trail_length (s of simulated time) as a float if finite and >= 0."""
    return check_nonnegative('trail_length', value, 's')


def check_frame_rate(value):
    """Return the view's frame_rate (Hz) as a float if finite and within [1, 240]."""
    return check_within('frame_rate', value, 1.0, 240.0, 'Hz')


def check_names(name, names, count=2):
    """Return ``names`` as a list of ``count`` different, non-empty strings."""
    names = list(names)
    if len(names) != count or not all(isinstance(n, str) and n for n in names) \
            or len(set(names)) != count:
        raise ValueError(f'{name} must be {count} different non-empty names, got {names!r}')
    return names


def check_nonempty(name, value, what):
    """Return the string ``value`` if it is not empty."""
    if not (isinstance(value, str) and value):
        raise ValueError(f'{name} must be a non-empty {what}')
    return value
