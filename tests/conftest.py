"""Shared pytest setup: loopback-only discovery, a private rclpy Context per test, and the marker rules.

Markers (declared in pyproject.toml; ``make test-fast`` runs tests/core, tests/contract and tests/nodes with
``-m "not multiprocess and not slow and not fuzz"``, about 50 s on 2 cores):

* ``ros``: the test starts rclpy in this process (``rclpy.init``). Applied here to every test under ROS_DIRS and
  every test that uses a ``ros_context*`` fixture, explicitly (``pytestmark`` or a decorator) elsewhere;
  :func:`_marker_rules` fails a test that calls ``rclpy.init`` without it.
* ``multiprocess``: the test starts processes of the project (python, bash, the project's console scripts).
  Set explicitly; :func:`_marker_rules` fails a test that starts one without it. Processes that libraries start
  for themselves (e.g. matplotlib's ``fc-list``) do not count.
* ``slow``: the test takes more than about 2 s on a 2-core machine (node tests that run several seconds of sim
  time, closed-loop runs, bag sweeps). Set explicitly; the terminal summary lists unmarked tests that took longer
  than ``SLOW_S`` (a listing, not a failure: durations depend on the load).
* ``fuzz``: the fuzz suite (tests/fuzz).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

# Tests never leave the loopback interface (see docs/design.md, "Isolation and DDS security").
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
# 16 MiB shared-memory segments for the large road patches (see the profile's comment).
os.environ.setdefault(
    'FASTRTPS_DEFAULT_PROFILES_FILE',
    str(Path(__file__).resolve().parents[1] / 'ros2_ws/src/nonplanar_msgs_py/config/fastdds_localhost.xml'),
)
# Make tests/rostest_util.py importable from every test folder.
sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture
def ros_context():
    """A private, initialised rclpy Context, shut down after the test (rclpy's own test style)."""
    import rclpy

    context = rclpy.context.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        context.try_shutdown()


@pytest.fixture
def ros_context_on_fresh_domain():
    """(Context, domain id): a private rclpy Context on a domain of its own, for tests that start processes."""
    import rclpy
    from rostest_util import fresh_domain_id

    domain = fresh_domain_id()
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        yield context, domain
    finally:
        context.try_shutdown()


#: Folders whose tests all run nodes in process: marked ``ros`` at collection.
ROS_DIRS = ('nodes', 'robustness', 'fuzz')
#: Fixtures that start rclpy: a test using one is marked ``ros`` at collection.
ROS_FIXTURES = frozenset({'ros_context', 'ros_context_on_fresh_domain'})
TESTS = Path(__file__).resolve().parent


def pytest_collection_modifyitems(items):
    """Mark ``ros`` the tests under ROS_DIRS and those that use a ROS_FIXTURES fixture."""
    for item in items:
        parts = Path(str(item.path)).resolve().relative_to(TESTS).parts
        if (len(parts) > 1 and parts[0] in ROS_DIRS) or ROS_FIXTURES & set(getattr(item, 'fixturenames', ())):
            item.add_marker(pytest.mark.ros)


#: An unmarked test that took longer than this [s] is listed in the summary as one to mark ``slow``.
SLOW_S = 3.0
#: Executables whose start makes a test ``multiprocess``: the project's own processes (names, then name prefixes).
PROJECT_PROCESSES = frozenset({'bash', 'sh', 'env'})
PROJECT_PROCESS_PREFIXES = ('python', 'nonplanar')


def _is_project_process(args) -> bool:
    """Whether ``Popen(args)`` starts a project process (see PROJECT_PROCESSES)."""
    words = os.fsdecode(args).split() if isinstance(args, (str, bytes, os.PathLike)) else [os.fsdecode(a) for a in args]
    name = os.path.basename(words[0]) if words else ''
    return name in PROJECT_PROCESSES or name.startswith(PROJECT_PROCESS_PREFIXES)


@pytest.fixture(autouse=True)
def _marker_rules(request, monkeypatch):
    """Fail a test that starts rclpy without the ``ros`` marker or a project process without ``multiprocess``, so
    that the marker expressions of ``make test-fast`` select what they say."""
    marks = {m.name for m in request.node.iter_markers()}
    if 'ros' not in marks:
        import rclpy

        def refuse_init(*args, **kwargs):
            pytest.fail(f'{request.node.nodeid} starts rclpy: mark it `ros` (see tests/conftest.py)', pytrace=False)

        monkeypatch.setattr(rclpy, 'init', refuse_init)
    if 'multiprocess' not in marks:
        nodeid = request.node.nodeid

        class GuardedPopen(subprocess.Popen):
            def __init__(self, args, *rest, **kwargs):
                if _is_project_process(args):
                    pytest.fail(f'{nodeid} starts a process: mark it `multiprocess` (see tests/conftest.py)')
                super().__init__(args, *rest, **kwargs)

        monkeypatch.setattr(subprocess, 'Popen', GuardedPopen)


def pytest_terminal_summary(terminalreporter):
    """List the tests that took longer than SLOW_S without the ``slow`` marker."""
    unmarked = [
        (rep.duration, rep.nodeid)
        for rep in terminalreporter.stats.get('passed', []) + terminalreporter.stats.get('failed', [])
        if rep.when == 'call' and rep.duration > SLOW_S and 'slow' not in rep.keywords
    ]
    if unmarked:
        terminalreporter.section(f'tests over {SLOW_S:g} s without the slow marker')
        for duration, nodeid in sorted(unmarked, reverse=True):
            terminalreporter.line(f'{duration:6.1f} s  {nodeid}')
