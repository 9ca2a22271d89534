"""
``python -m dpend_ros.core.tvlqr``: plan the shipped TVLQR swing-ups anew.

A public command, kept at this name: it runs :func:`dpend_ros.core.entries.make_plans`,
which writes each leaderboard's plan (:mod:`dpend_ros.core.control.tvlqr`) into the
package's plans folder. The controller itself is :mod:`dpend_ros.core.control.tvlqr`.
"""

from dpend_ros.core import entries


def main():
    """Plan the shipped swing-ups anew, each into its file."""
    entries.make_plans()


if __name__ == '__main__':
    main()
