"""The process helpers of tests/rostest_util.py: a test that starts a process never hangs on what it leaves."""

from __future__ import annotations

import os
import time

import pytest
from rostest_util import fresh_domain_id, process_group_members, start_in_fresh_shell, wait_exit

pytestmark = pytest.mark.multiprocess


def test_wait_exit_fails_and_kills_a_process_group_left_behind_that_holds_the_output_open():
    # The shell exits at once; its background child keeps the shared stdout pipe open (as a node a launcher
    # left behind does). Waiting for the end of the output would block for the child's whole life.
    proc = start_in_fresh_shell("bash -c 'sleep 300 & echo started; exit 0'", fresh_domain_id())
    t0 = time.monotonic()
    with pytest.raises(AssertionError, match='kept its output open') as failure:
        wait_exit(proc, timeout_s=2.0)
    # bounded: the timeout, then at most the drain after the kill (generous for a loaded machine)
    assert time.monotonic() - t0 < 2.0 + 15.0
    assert 'started' in str(failure.value)
    assert not process_group_members(proc.pid), 'the leftover sleep was not killed'


def test_wait_exit_fails_when_the_group_outlives_a_process_that_closed_its_output():
    # The child does not hold the pipe (its output goes to /dev/null): the output ends with the shell, and the
    # leftover is found in the process group and killed.
    proc = start_in_fresh_shell("bash -c 'sleep 300 >/dev/null 2>&1 & exit 0'", fresh_domain_id())
    with pytest.raises(AssertionError, match='of its group outlived it'):
        wait_exit(proc, timeout_s=20.0)
    assert not process_group_members(proc.pid)


def test_wait_exit_returns_the_code_and_output_of_a_process_that_ends_cleanly():
    proc = start_in_fresh_shell("bash -c 'echo done; exit 3'", fresh_domain_id())
    assert wait_exit(proc, timeout_s=20.0) == (3, 'done\n')
    assert os.getpgid(os.getpid()) != proc.pid  # the process led a group of its own, not the test's
