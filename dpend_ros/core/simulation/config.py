"""
The configuration of one simulated pendulum and its real-time loop, validated whole.

A node's parameters are flat values; :meth:`SimConfig.from_values` checks a full set of
them together (publish_rate against dt, the integrator against its table) and gives the
objects the core runs on. The sim node validates a candidate set with it in its on-set
callback, and hands the result to :meth:`~.realtime.RealTimeLoop.configure`.
"""

from dataclasses import dataclass
import math

from dpend_ros.core.model import physics
from dpend_ros.core.simulation import hardware
from dpend_ros.core.simulation.commands import DEFAULT_COMMAND_TIMEOUT, DEFAULT_MAX_EFFORT
from dpend_ros.core.simulation.simulation import DEFAULT_GHOST_OFFSET, InitialConditions
from dpend_ros.core.validate import (
    check_command_timeout, check_factor, check_finite, check_ghost_offset, check_ghosts,
    check_lockstep_timeout, check_max_effort, check_measurement_delay,
    check_nonnegative_list, check_publish_rate, check_real_time_factor, check_seed,
    check_sim_dt, check_state)

#: The names of the initial conditions, in InitialConditions' order.
INITIAL_NAMES = ('initial_phi1', 'initial_phi2', 'initial_omega1', 'initial_omega2')
#: The names that set the schedule and the pace.
TIMING_NAMES = ('dt', 'publish_rate', 'real_time_factor')
#: Wall time (s) without a command, in lockstep, before "waiting for effort_commands".
DEFAULT_LOCKSTEP_TIMEOUT = 1.0
#: Every name that :meth:`SimConfig.from_values` reads, with its default: the sim node
#: declares its parameters with these.
DEFAULT_VALUES = {
    **{name: getattr(physics.Params(), name) for name in physics.PARAM_NAMES},
    'initial_phi1': 2.0, 'initial_phi2': 2.5, 'initial_omega1': 0.0, 'initial_omega2': 0.0,
    'dt': 1e-3, 'publish_rate': 100.0, 'real_time_factor': 1.0,
    'integrator': physics.DEFAULT_INTEGRATOR, 'max_effort': list(DEFAULT_MAX_EFFORT),
    'command_timeout': DEFAULT_COMMAND_TIMEOUT, 'lockstep': False,
    'lockstep_timeout': DEFAULT_LOCKSTEP_TIMEOUT, 'paused': False, 'ghosts': 0,
    'ghost_offset': DEFAULT_GHOST_OFFSET,
    'measurement_noise': [0.0, 0.0, 0.0, 0.0], 'measurement_delay': 0.0, 'noise_seed': 0,
    'torque_response': 1.0, 'torque_noise': [0.0, 0.0], 'perturbations': [],
    'allow_negative_losses': False,
}
#: The names of the sensor model.
SENSOR_NAMES = ('measurement_noise', 'measurement_delay', 'noise_seed')
#: The names of the actuator model (it draws from noise_seed too, on a stream of its own).
ACTUATOR_NAMES = ('torque_response', 'torque_noise', 'perturbations', 'noise_seed')
NAMES = tuple(DEFAULT_VALUES)


@dataclass(frozen=True)
class SimConfig:
    """
    A validated configuration.

    :param params: the physical parameters
    :param initial: where a reset starts from
    :param dt: the integration step, s
    :param publish_rate: published samples per simulated second, Hz
    :param real_time_factor: simulated s per wall s (0: as fast as possible)
    :param integrator: a name of :data:`dpend_ros.core.model.physics.INTEGRATORS`
    :param max_effort: torque limits (tau1_max, tau2_max), N m
    :param command_timeout: simulated s a command holds (0: forever)
    :param lockstep: wait at each sample for one command
    :param lockstep_timeout: wall s without a command before a lockstep warning
    :param paused: the user's pause
    :param ghosts: ghost pendulums beside this one
    :param ghost_offset: offset in phi2 between two ghosts at their start, rad
    :param sensor: (noise, delay, seed) of the sensor on joint_states (core.hardware)
    :param actuator: (response, noise, pulses, seed) of the actuator (core.hardware)
    """

    params: physics.Params
    initial: InitialConditions
    dt: float
    publish_rate: float
    real_time_factor: float
    integrator: str
    max_effort: tuple
    command_timeout: float
    lockstep: bool
    lockstep_timeout: float
    paused: bool
    ghosts: int
    ghost_offset: float
    sensor: tuple = ((0.0, 0.0, 0.0, 0.0), 0.0, 0)
    actuator: tuple = (1.0, (0.0, 0.0), (), 0)

    @classmethod
    def from_values(cls, values):
        """
        Validate ``{name: value}`` (every name of :data:`NAMES`) and build the config.

        :raises ValueError: naming the first value that is wrong and why
        """
        for name in physics.SIGNED_NAMES:
            # Params takes losses that put energy in (robustness batteries); the sim only
            # when asked to, since a negative damping is far more often a typo.
            value = check_finite(name, values[name], physics.PARAM_UNITS[name])
            if value < 0.0 and values['allow_negative_losses'] is not True:
                raise ValueError(
                    f'{name} must be a finite number >= 0 {physics.PARAM_UNITS[name]}, '
                    f'got {value!r}; set allow_negative_losses to true for a loss that '
                    'puts energy in')
        params = physics.Params(*(values[name] for name in physics.PARAM_NAMES))
        initial = InitialConditions(*(check_finite(name, values[name])
                                      for name in INITIAL_NAMES))
        # Sample 0 is published as it is: its momenta and its energy must be finite too.
        try:
            start = check_state(physics.state_from_omega(*(getattr(initial, n) for n in (
                'phi1', 'phi2', 'omega1', 'omega2')), params))
            sound = math.isfinite(physics.hamiltonian(start, params))
        except (ValueError, OverflowError):
            sound = False
        if not sound:
            raise ValueError(
                f'initial_phi1 = {initial.phi1!r} rad, initial_phi2 = {initial.phi2!r} rad, '
                f'initial_omega1 = {initial.omega1!r} rad/s and initial_omega2 = '
                f'{initial.omega2!r} rad/s give momenta or an energy beyond the finite '
                f'numbers with m1 = {params.m1!r} kg, m2 = {params.m2!r} kg, l1 = '
                f'{params.l1!r} m, l2 = {params.l2!r} m, r1 = {params.com1!r} m, r2 = '
                f'{params.com2!r} m, I1 = {params.inertia1!r} kg m^2, I2 = '
                f'{params.inertia2!r} kg m^2, Ir = {params.Ir!r} kg m^2 and gr = '
                f'{params.gr!r}')
        dt = check_sim_dt(values['dt'])
        return cls(
            params, initial, dt, check_publish_rate(values['publish_rate'], dt),
            check_real_time_factor(values['real_time_factor']),
            physics.check_integrator(values['integrator']),
            check_max_effort(values['max_effort']),
            check_command_timeout(values['command_timeout']),
            bool(values['lockstep']), check_lockstep_timeout(values['lockstep_timeout']),
            bool(values['paused']), check_ghosts(values['ghosts']),
            check_ghost_offset(values['ghost_offset']), check_sensor(values),
            check_actuator(values))


def check_sensor(values):
    """Return (noise, delay, seed) of the sensor that ``values`` describe; ValueError if bad."""
    noise = check_nonnegative_list('measurement_noise', values['measurement_noise'], 4,
                                   'rad, rad/s', '[q1, q2, dq1, dq2]')
    return (noise, check_measurement_delay(values['measurement_delay']),
            check_seed('noise_seed', values['noise_seed']))


def check_actuator(values):
    """Return (response, noise, pulses, seed) of the actuator in ``values``; ValueError if bad."""
    return (check_factor('torque_response', values['torque_response'], 2.0),
            check_nonnegative_list('torque_noise', values['torque_noise'], 2, 'N m',
                                   '[tau1, tau2]'),
            hardware.check_pulses(values['perturbations']),
            check_seed('noise_seed', values['noise_seed']))
