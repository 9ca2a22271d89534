"""What a test needs from the machine: a skip outside CI, a failure under CI=true."""

import os

import pytest


def need(condition, reason):
    """
    Skip the calling test unless ``condition``, saying why; under CI=true, fail instead.

    CI installs every tool that the tests need (.ci/run), so a missing one there is a
    broken install, not a reason to pass quietly.
    """
    if condition:
        return
    if os.environ.get('CI') == 'true':
        pytest.fail(f'CI=true, and {reason}', pytrace=False)
    pytest.skip(reason)
