"""Recorder-style rows made by the core alone, with no ROS: what a CSV of a run holds."""

from dpend_ros.core.model import physics
from dpend_ros.core.simulation import fields
from dpend_ros.core.simulation.simulation import InitialConditions, Simulation


def recorded_rows(start, every, steps, dt=1e-3, **params):
    """Return samples as the recorder writes them, every ``every`` steps of dt (s)."""
    sim = Simulation(physics.Params(**params), InitialConditions(*start), dt,
                     publish_rate=1.0 / (every * dt), command_timeout=0.0)
    rows = [dict(zip(fields.PHASE_FIELDS, fields.phase_row(sim.sample())))]
    while len(rows) <= steps // every:
        for sample in sim.advance(sim.next_sample_time(), 10 ** 6):
            rows.append(dict(zip(fields.PHASE_FIELDS, fields.phase_row(sample))))
    return rows
