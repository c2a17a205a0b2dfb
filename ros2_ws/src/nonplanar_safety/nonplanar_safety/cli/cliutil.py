"""What the project's command-line programs share: one-line usage errors, output into a pipe that closes early.

:class:`ArgumentParser` is argparse's, with a usage error printed as the single line ``<prog>: error: ...``
(and where ``--help`` is) on stderr, exit code :data:`EXIT_USAGE`.

:func:`quiet_broken_pipe` is the recipe of the Python documentation (``signal`` module, "Note on SIGPIPE"):
on ``BrokenPipeError`` the rest of the output is sent to ``os.devnull`` (so that the interpreter's final flush
of ``sys.stdout`` does not raise again) and the program exits with :data:`EXIT_BROKEN_PIPE`, without a
traceback. The exit code is 1, not 0: the output was cut short, and a pipeline under ``set -o pipefail``
should see that; a shell without ``pipefail`` (``| head``) only sees the last command's status.

:func:`asks_for_help` tells a program that also takes ROS arguments whether ``-h`` / ``--help`` is among its own
arguments, without importing rclpy: a ``--help`` answers before the slow imports.

:func:`parse_road_lane` reads the ``ROAD:LANE`` of the route options (``--from`` / ``--to`` of ``nonplanar-road
route`` and ``nonplanar-envelope``); bad text raises :class:`UsageError` naming the option.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Iterator, Sequence
from typing import NoReturn

__all__ = [
    'EXIT_BROKEN_PIPE',
    'EXIT_USAGE',
    'HELP_FLAGS',
    'ArgumentParser',
    'UsageError',
    'asks_for_help',
    'parse_road_lane',
    'quiet_broken_pipe',
]

#: Exit code of a command whose standard output was closed before it had written everything.
EXIT_BROKEN_PIPE = 1
#: Exit code of a usage error (argparse's).
EXIT_USAGE = 2
#: The options that ask a program for its help text.
HELP_FLAGS = ('-h', '--help')


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser; a usage error is one line on stderr (no usage block), exit code :data:`EXIT_USAGE`."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f'{self.prog}: error: {message} (see {self.prog} --help)\n')


@contextlib.contextmanager
def quiet_broken_pipe() -> Iterator[None]:
    """Run the body; on ``BrokenPipeError`` silence stdout and ``raise SystemExit(EXIT_BROKEN_PIPE)``."""
    try:
        yield
        sys.stdout.flush()  # a pipe closed after the last write shows here, not at interpreter exit
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        raise SystemExit(EXIT_BROKEN_PIPE) from None


def asks_for_help(argv: Sequence[str]) -> bool:
    """``-h`` or ``--help`` among the program's own arguments of ``argv`` (program name first): those before
    ``--ros-args`` or after the ``--`` that ends a ROS arguments section (rcl's command-line syntax)."""
    own, in_ros = [], False
    for arg in argv[1:]:
        if arg == '--ros-args':
            in_ros = True
        elif in_ros and arg == '--':
            in_ros = False
        elif not in_ros:
            own.append(arg)
    return any(a in HELP_FLAGS for a in own)


class UsageError(ValueError):
    """Bad command-line input found after argparse (the message names the option); the program prints it as
    ``<prog>: error: ...`` and exits with :data:`EXIT_USAGE`."""


def parse_road_lane(text: str, option: str) -> tuple[str, int]:
    """``ROAD:LANE`` -> (road id, lane id): the text before the last ``:`` is the road id (stripped, any text but
    empty: OpenDRIVE ids are strings), after it a nonzero integer lane id (e.g. ``'12:-1'`` -> ``('12', -1)``).

    Raises:
        UsageError: naming ``option`` (e.g. ``'--from'``) and quoting ``text``.
    """
    road, sep, lane = text.rpartition(':')
    try:
        lane_id = int(lane) if sep and road.strip() else 0
    except ValueError:
        lane_id = 0
    if lane_id == 0:
        raise UsageError(f'{option}: expected ROAD:LANE (a road id and a nonzero lane id, e.g. 12:-1), got {text!r}')
    return road.strip(), lane_id


def parse_mu_profile(text: str, option: str = '--mu-profile'):
    """A friction profile from ``S:MU,S:MU,...`` (stations [m] strictly increasing, each MU holding to the next
    station, the last to the road's end; ``S:-`` for a stretch where the adherence is unknown), as a
    :class:`~nonplanar_safety.road.friction.FrictionProfile`. UsageError naming ``option`` otherwise."""
    import math

    import numpy as np

    from ..road.errors import RoadError, short_repr
    from ..road.friction import FrictionProfile

    starts, values = [], []
    for i, item in enumerate(str(text).split(',')):
        station, sep, value = item.strip().partition(':')
        try:
            if not sep:
                raise ValueError
            s = float(station)
            mu = math.nan if value.strip() == '-' else float(value)
            if not math.isfinite(s) or (not math.isnan(mu) and not math.isfinite(mu)):
                raise ValueError
        except ValueError:
            raise UsageError(
                f'{option}: entry {i} {short_repr(item)}: expected S:MU (station [m], adherence; S:- for unknown)'
            ) from None
        starts.append(s)
        values.append(mu)
    try:
        return FrictionProfile(np.array(starts), np.array(values))
    except RoadError as exc:
        raise UsageError(f'{option}: {exc}') from None
