"""
The real robots' plants: the dfki double_pendulum project's identified designs and files.

The dfki-ric-underactuated-lab double_pendulum project identifies the parameters of its
hardware and stores each model as a flat ``model_parameters.yml`` (``m1: 0.52``, one
name a line, SI units): masses m, lengths l, centre-of-mass distances r, inertias I
about the joints, motor inertia Ir, gear ratio gr, damping b, Coulomb friction cf,
gravity g and torque limits tl. This module reads such files into this package's names
(:class:`dpend_ros.core.model.physics.Params` and the torque limits, N m), and ships three
identified designs under the names that project gives them (:data:`DESIGNS`).

Their friction is cf atan(100 w), which is :data:`physics.FRICTION_SHAPES` ``atan`` at
friction_velocity 0.01 rad/s; their second angle is relative to link 1, while this
package's interfaces keep absolute angles (the plant is the same, see docs/physics.md).
No YAML library is needed: the format is a flat mapping of names to numbers, and
anything else in a file is refused with its line.
"""

import math
import os

from dpend_ros.core.model import physics

#: The shipped identified designs, by the dfki project's design and model names.
DESIGNS = ('design_A.0/model_2.0', 'design_C.0/model_3.0', 'design_C.1/model_1.0',
           'design_C.1/model_1.1')
#: The names a model_parameters.yml may hold; each is a physics.Params field of the same
#: name, except the torque limits tl1 and tl2 (N m), which become max_effort.
FILE_NAMES = ('m1', 'm2', 'l1', 'l2', 'r1', 'r2', 'I1', 'I2', 'Ir', 'gr', 'b1', 'b2',
              'cf1', 'cf2', 'g', 'tl1', 'tl2')
#: What every dfki model implies beyond its file: their friction shape and its velocity.
DFKI_FRICTION = {'friction_shape': 'atan', 'friction_velocity': 0.01}
_HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'designs')


def design_path(name):
    """Return the shipped file of design ``name`` (one of :data:`DESIGNS`)."""
    if name not in DESIGNS:
        raise ValueError(f"no design {name!r}; the shipped ones are {', '.join(DESIGNS)}")
    return os.path.join(_HERE, name.replace('/', '_') + '.yml')


def parse_model_parameters(text, source='model_parameters.yml'):
    """
    Return ``{name: value}`` of a dfki model_parameters.yml's text.

    :raises ValueError: naming ``source`` and the line: an unknown name, a value that is
        not a finite number, a repeated name, or a line that is not ``name: number``
    """
    values = {}
    for number, line in enumerate(text.splitlines(), 1):
        body = line.split('#', 1)[0].strip()
        if not body:
            continue
        name, colon, value = body.partition(':')
        name = name.strip()
        where = f'{source}:{number}'
        if not colon:
            raise ValueError(f'{where}: expected a line name: number, got {line.strip()!r}')
        if name not in FILE_NAMES:
            raise ValueError(f'{where}: unknown name {name!r}; a model_parameters.yml '
                             f"holds {', '.join(FILE_NAMES)}")
        if name in values:
            raise ValueError(f'{where}: {name} is given twice')
        try:
            number_value = float(value)
        except ValueError:
            number_value = math.nan
        if not math.isfinite(number_value):
            raise ValueError(f'{where}: {name} must be a finite number, got {value.strip()!r}')
        values[name] = number_value
    return values


def read_model_parameters(source):
    """
    Return ``{name: value}`` of a model_parameters.yml, given by path or design name.

    :raises ValueError: naming the file: missing, unreadable or malformed
    """
    path = design_path(source) if source in DESIGNS else source
    try:
        with open(path, encoding='utf-8') as f:
            text = f.read()
    except OSError as error:
        raise ValueError(f'cannot read the plant file {path}: {error.strerror} (give a '
                         f"model_parameters.yml or one of {', '.join(DESIGNS)})") from None
    except UnicodeDecodeError:
        raise ValueError(f'the plant file {path} is not text') from None
    return parse_model_parameters(text, path)


def plant_values(source):
    """
    Return the sim's parameter values that a model_parameters.yml (or design) sets.

    The keys are physics.Params names (with the dfki friction shape) and ``max_effort``
    [tl1, tl2] in N m when the file gives both limits. Names the file lacks are left out,
    so that they keep their own values. A r or I of 0 would mean the point mass's value
    in this package, so the file must give them > 0.

    :raises ValueError: naming the file and the problem, including values that are not a
        plant's (Params' own checks)
    """
    given = read_model_parameters(source)
    values = dict(DFKI_FRICTION)
    for name, value in given.items():
        if name in ('r1', 'r2', 'I1', 'I2') and value <= 0.0:
            raise ValueError(f'{source}: {name} must be > 0, got {value!r}')
        if name not in ('tl1', 'tl2'):
            values[name] = value
    if 'tl1' in given or 'tl2' in given:
        if not ('tl1' in given and 'tl2' in given):
            raise ValueError(f'{source}: give both torque limits tl1 and tl2, or neither')
        values['max_effort'] = [given['tl1'], given['tl2']]
    try:
        physics.Params(**{n: v for n, v in values.items() if n != 'max_effort'})
    except ValueError as error:
        raise ValueError(f'{source}: {error}') from None
    return values


def load_params(source, **overrides):
    """
    Return the :class:`physics.Params` of a model_parameters.yml or design, with overrides.

    Names the file lacks take Params' defaults. ``overrides`` (Params names) win over the
    file, as the leaderboards set Ir, b and cf to 0 on design C.1.
    """
    values = {n: v for n, v in plant_values(source).items() if n != 'max_effort'}
    values.update(overrides)
    return physics.Params(**values)


def torque_limits(source):
    """Return the torque limits (tl1, tl2) in N m that a file gives, or None."""
    limits = plant_values(source).get('max_effort')
    return None if limits is None else tuple(limits)
