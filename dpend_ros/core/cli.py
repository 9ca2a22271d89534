"""What the command-line tools share (plot, chaos, benchmark): pure Python, no rclpy."""

import argparse
import math
import signal
import sys

#: The exit code after Ctrl-C, as a shell reports a process ended by SIGINT.
INTERRUPTED = 130


def without_ros_args(argv):
    """
    Return ``argv`` without its ROS sections: ``--ros-args ...`` up to ``--`` or the end.

    ``ros2 run`` and ``ros2 launch`` may append such a section (a remap, a log level) to
    any executable's arguments; the tools take none of them. This is rclpy's
    remove_ros_args, with no rclpy.
    """
    kept = []
    inside = False
    for arg in argv:
        if inside:
            inside = arg != '--'
        elif arg == '--ros-args':
            inside = True
        else:
            kept.append(arg)
    return kept


def count(text):
    """Parse a command-line count, a whole number >= 1 (an argparse ``type``)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a whole number: {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {text}')
    return value


def positive(text):
    """Parse a finite number > 0 from the command line (an argparse ``type``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f'must be a finite number > 0, got {text}')
    return value


def run(prog, parser, errors, args=None):
    """
    Parse the command line, run the chosen subcommand and exit with its code.

    The subcommand is ``options.run(options, options.parser)``. An exception of the
    ``errors`` types is a user's problem: its message, prefixed with the command, goes to
    stderr and the code is 1. Ctrl-C ends with 130, after the subcommand kept what it had
    done; it is taken even when the parent ignores SIGINT (a background job), as the
    nodes take it too.
    """
    signal.signal(signal.SIGINT, signal.default_int_handler)
    argv = without_ros_args(args if args is not None else sys.argv)[1:]
    options = parser.parse_args(argv)
    try:
        code = options.run(options, options.parser)
    except errors as error:
        print(f'{prog} {options.command}: error: {error}', file=sys.stderr)
        code = 1
    except KeyboardInterrupt:
        print(f'{prog} {options.command}: interrupted', file=sys.stderr)
        code = INTERRUPTED
    sys.exit(code)
