"""
The data of dpend_ros's topic contracts: field lists, labels and rows, free of ROS.

A contract's data is core; its QoS and its message encoding are ROS
(:mod:`dpend_ros.ros.topics`). So the recorder's CSV columns, which are the phase_state
fields, are known to ``plot`` and ``chaos`` without rclpy.

- phase_state: one whole sample per message, the values of :data:`PHASE_FIELDS` in that
  order, the label naming them so that a reader checks what it reads. The recorder's CSV
  columns are the same fields in the same order. The first eight are the original
  contract; new fields are only ever appended. Units: t in s; phi1, phi2 in rad; omega1,
  omega2 in rad/s; p1, p2 in kg m^2/s; H and W in J; episode and sample are counts; m1,
  m2 in kg; l1, l2 in m; g in m/s^2; tau1, tau2 in N m; b1, b2 in N m s/rad; cf1, cf2 in
  N m; friction_velocity in rad/s; r1, r2 in m; I1, I2, Ir in kg m^2; gr a ratio;
  friction_shape the index of the shape in physics.FRICTION_SHAPES (0 tanh, 1 atan). The
  link fields are the values in force (r1 is l1 when the parameter r1 is 0, and so on).
  The fields above are the true state; ``*_measured`` (rad, rad/s) are what the sensor
  read and joint_states carried for the same sample: the true values with an ideal
  sensor. tau1 and tau2 are the commands (clamped) in force for the step that follows;
  ``*_applied`` (N m) are the torques the actuator applied over the step before the
  sample (after its response, noise, clamp and perturbations), which W accounts for.
- ghost_states: rows labelled :data:`GHOST_ROWS`, one per ghost, of :data:`GHOST_COLUMNS`
  (the sample's t in s, and the ghost's phi1 and phi2 in rad).
- effort_commands: [tau1, tau2] in N m, optionally labelled :data:`EFFORT_LABEL`.
"""

import functools
import math

from dpend_ros.core.model import physics

#: phase_state's fields in message order, which is also the recorder's CSV header.
PHASE_FIELDS = ('t', 'phi1', 'phi2', 'omega1', 'omega2', 'p1', 'p2', 'H',
                'episode', 'sample', 'm1', 'm2', 'l1', 'l2', 'g',
                'tau1', 'tau2', 'W', 'b1', 'b2', 'cf1', 'cf2', 'friction_velocity',
                'r1', 'r2', 'I1', 'I2', 'Ir', 'gr', 'friction_shape',
                'phi1_measured', 'phi2_measured', 'omega1_measured', 'omega2_measured',
                'tau1_applied', 'tau2_applied')
#: Fields that count or index things; the message carries them as float64 like the rest.
INTEGER_FIELDS = frozenset(('episode', 'sample', 'friction_shape'))
#: The fields a recording made before the rigid links lacks; such a run had point masses.
LINK_FIELDS = physics.LINK_NAMES + ('friction_shape',)
PHASE_LABEL = ','.join(PHASE_FIELDS)

GHOST_ROWS = 'ghost'
GHOST_COLUMNS = 't,phi1,phi2'

EFFORT_LABEL = 'tau1,tau2'


def phase_row(sample):
    """Return the values of a :class:`~.simulation.Sample` in PHASE_FIELDS order."""
    t, state, omega, h, episode, index, params, tau, work, _, measured, applied = sample
    phi1, phi2, p1, p2 = state
    masses, losses = _param_values(params)
    return (t, phi1, phi2, *omega, p1, p2, h, float(episode), float(index), *masses, *tau,
            work, *losses, *(measured or (phi1, phi2) + omega), *applied)


#: The last Params that phase_row met, and its two runs of values: a sim's samples share
#: one Params until a parameter changes (an identity test; Params' == says "the same
#: plant", which two Params with different fields can be). One tuple, swapped whole.
_last_params = (None, None)


def _param_values(p):
    """Return the two runs of phase_row's values that come from the Params ``p``."""
    global _last_params
    last, values = _last_params
    if last is not p:
        values = ((p.m1, p.m2, p.l1, p.l2, p.g),
                  (p.b1, p.b2, p.cf1, p.cf2, p.friction_velocity, p.com1, p.com2,
                   p.inertia1, p.inertia2, p.Ir, p.gr, float(p.shape_index)))
        _last_params = (p, values)
    return values


def row_params(row):
    """
    Return the :class:`dpend_ros.core.model.physics.Params` of one sample or CSV row.

    :param row: ``{field: value}`` with the parameter fields; those of :data:`LINK_FIELDS`
        may be missing (a recording from before them), and then take their defaults
    :raises ValueError: from Params, naming a value that is not a pendulum's
    """
    return physics.Params(**{name: row[name] for name in physics.PARAM_NAMES if name in row})


@functools.lru_cache(maxsize=16)
def _missing(names):
    """Return the PHASE_FIELDS that ``names`` lacks (a sim's every sample has one label)."""
    present = set(names)
    return [f for f in PHASE_FIELDS if f not in present]


def phase_values(names, data):
    """
    Return ``{field: value}`` of one phase_state sample, integers for INTEGER_FIELDS.

    :param names: the field names the sample's label gives, in order
    :param data: the values, as many as ``names``
    :raises ValueError: naming what does not fit. Fields beyond PHASE_FIELDS (from a
        newer sim) are kept; any missing one is an error.
    """
    if len(names) != len(data):
        raise ValueError(f'the layout names {len(names)} fields but the message has '
                         f'{len(data)} values')
    missing = _missing(tuple(names))
    if missing:
        raise ValueError(f"the layout lacks the field(s) {', '.join(missing)}")
    values = dict(zip(names, data))
    for name in INTEGER_FIELDS:
        if not math.isfinite(values[name]):
            raise ValueError(f'{name} is {values[name]!r}, not a count')
        values[name] = int(values[name])
    return values
