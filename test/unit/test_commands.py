"""dpend_ros.core.commands: the clamp, the hold and the timeout of torque commands."""

import math

from dpend_ros.core import commands
from dpend_ros.core.commands import CommandHold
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
