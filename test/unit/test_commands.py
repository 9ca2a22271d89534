"""dpend_ros.core.simulation.commands: the clamp, the hold and the timeout of torque commands."""

import math

from dpend_ros.core.simulation import commands
from dpend_ros.core.simulation.commands import CommandHold
import numpy as np
import pytest


def test_clamp():
    assert commands.clamp((12.0, -3.0), (10.0, 10.0)).tau == (10.0, -3.0)
    assert commands.clamp((12.0, -3.0), (10.0, 10.0)).clamped
    assert not commands.clamp((1.0, -3.0), (10.0, 10.0)).clamped
    command = commands.clamp((1.0, -3.0), (0.0, 2.0))
    assert command == ((1.0, -3.0), (0.0, -2.0), (0.0, 2.0)) and command.clamped
    # A passive joint reports +0.0, never -0.0, whatever the sign of the command.
    assert [math.copysign(1.0, v) for v in commands.clamp((5.0, -5.0), (0.0, 0.0)).tau] \
        == [1.0, 1.0]


def test_a_command_holds_for_the_timeout_and_lapses_to_zero():
    hold = CommandHold((10.0, 10.0), 0.5)
    hold.take(hold.clamp((1.0, 2.0)), 3.0)
    assert hold.tau == (1.0, 2.0) and hold.lapses_at == 3.5
    hold.lapse()
    assert hold.tau == (0.0, 0.0) and hold.timeouts == 1 and hold.lapses_at == math.inf


def test_zero_never_lapses_and_lockstep_holds_forever():
    hold = CommandHold((10.0, 10.0), 0.5)
    hold.take(hold.clamp((0.0, 0.0)), 1.0)
    assert hold.lapses_at == math.inf
    hold.take(hold.clamp((1.0, 0.0)), 1.0)
    hold.hold_forever(True)
    assert hold.lapses_at == math.inf
    hold.hold_forever(False)
    assert hold.lapses_at == 1.5
    hold.set_command_timeout(0.0)
    assert hold.lapses_at == math.inf


def test_new_limits_clamp_the_request_again():
    hold = CommandHold((1.0, 1.0), 0.0)
    hold.take(hold.clamp((5.0, -5.0)), 0.0)
    assert hold.tau == (1.0, -1.0)
    hold.set_max_effort((3.0, 10.0), 0.1)
    assert hold.tau == (3.0, -5.0)
    with pytest.raises(ValueError, match=r'max_effort must be two finite numbers >= 0 N m'):
        hold.set_max_effort((1.0, math.nan), 0.2)
    assert hold.max_effort == (3.0, 10.0)


def test_the_clamp_over_rows_is_the_scalar_clamp_of_each_row_signed_zeros_and_nan_included():
    values = [-7.0, -6.0, -0.0, 0.0, 1e-300, 5.9, 6.0, 6.5, math.inf, -math.inf, math.nan]
    for limits in ((6.0, 0.0), (0.0, 6.0), (2.5, 2.5)):
        tau1 = np.array(values)
        tau2 = np.array(values[::-1])
        rows = commands.clamp_rows((tau1, tau2), limits)
        for i in range(len(values)):
            alone = commands.clamp((tau1[i], tau2[i]), limits).tau
            for a, b in zip(alone, (rows[0][i], rows[1][i])):
                assert a == b and math.copysign(1.0, a) == math.copysign(1.0, b)
