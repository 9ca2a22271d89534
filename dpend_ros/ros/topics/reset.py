"""
The sim's ``reset`` service (std_srvs/Trigger): its reply names the episode it began.

The sim writes the reply; the benchmark's lanes read the episode from it, so that a reset
answered late (a loaded machine) is never taken for a later one.
"""

import re

#: The service's name, in the sim's namespace.
SERVICE = 'reset'

_EPISODE = re.compile(r'\(episode (\d+)\)')


def reply(t, episode, initial):
    """Return the reply to a reset at sim time ``t`` (s) that began ``episode``."""
    return f'reset at t={t!r} s (episode {episode}): {initial}'


def episode_of(message):
    """Return the episode a reset's reply names, or None for a reply that names none."""
    found = _EPISODE.search(message)
    return int(found.group(1)) if found else None
