"""Fuzz suite setup: hypothesis profiles, the time box of ``make fuzz``, a memory cap, the shared ROS context and the
summary line with the number of messages and parameter sets tried.

Profiles (``HYPOTHESIS_PROFILE``; applied to the fuzz tests only):

* ``fuzz_ci`` (``make test``; any other or no HYPOTHESIS_PROFILE): 24 examples per test, derandomized (the same
  examples every run), no deadline (the first example of a node pays for its solver set-up), no database; the
  whole suite in 30-70 s on this 2-core machine.
* ``fuzz`` (``make fuzz``): random examples in rounds of ``max_examples`` until the test's share of
  ``FUZZ_BUDGET_S`` (default 1200 s, split evenly over the fuzz tests) is used up.
* ``fuzz_random``: ``fuzz`` without the explicit examples (the inputs that once broke a node): what random
  generation finds on its own.

fuzz_ci and fuzz try the explicit examples first.
"""

from __future__ import annotations

import os
import resource

import pytest
from hypothesis import HealthCheck, Phase, settings

SUPPRESS = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]
# No shrinking: the harness records every distinct failure itself (fuzz_harness.Session) and keeps the shortest
# example of each; hypothesis never sees a failing example, so there is nothing to shrink.
PHASES = (Phase.explicit, Phase.generate)
settings.register_profile(
    'fuzz_ci',
    max_examples=24,
    deadline=None,
    database=None,
    derandomize=True,
    suppress_health_check=SUPPRESS,
    phases=PHASES,
)
settings.register_profile(
    'fuzz',
    max_examples=200,
    deadline=None,
    database=None,
    derandomize=False,
    suppress_health_check=SUPPRESS,
    phases=PHASES,
)
settings.register_profile('fuzz_random', settings.get_profile('fuzz'), phases=(Phase.generate,))
#: The profile of the fuzz tests: HYPOTHESIS_PROFILE if it names one of them, else fuzz_ci. Applied to these tests
#: only (:func:`fuzz_settings`), never loaded globally: the other hypothesis tests keep their own settings.
PROFILE = os.environ.get('HYPOTHESIS_PROFILE', '')
PROFILE = PROFILE if PROFILE in ('fuzz', 'fuzz_random') else 'fuzz_ci'

#: Total wall time of the fuzz tests under the ``fuzz`` profile [s].
BUDGET_S = float(os.environ.get('FUZZ_BUDGET_S', '1200'))
#: Address space the fuzz tests may add to the process [bytes]: an input that makes a node allocate more gets a
#: MemoryError (recorded as a finding) instead of swapping the machine.
MEMORY_HEADROOM = 6 << 30

#: Wall time spent in the fuzz tests (setup, call, teardown) [s]: the summary's figure, whatever else runs.
_FUZZ_SECONDS = [0.0]


def pytest_runtest_logreport(report):
    if 'tests/fuzz/' in report.nodeid.replace('\\', '/') or report.nodeid.startswith('test_fuzz_'):
        _FUZZ_SECONDS[0] += report.duration


def pytest_collection_modifyitems(config, items):
    n = sum(1 for item in items if item.get_closest_marker('fuzz'))
    config._fuzz_share_s = BUDGET_S / max(n, 1)  # plugin state on the config


@pytest.fixture
def fuzz_budget_s(request) -> float | None:
    """This test's share of the time box under the ``fuzz`` profiles; None under ``fuzz_ci`` (one round)."""
    return request.config._fuzz_share_s if PROFILE != 'fuzz_ci' else None


@pytest.fixture
def fuzz_settings() -> settings:
    """The hypothesis settings of the fuzz tests (the profile :data:`PROFILE`)."""
    return settings.get_profile(PROFILE)


def _vm_size() -> int:
    with open('/proc/self/status') as f:
        for line in f:
            if line.startswith('VmSize:'):
                return int(line.split()[1]) * 1024
    return 0


@pytest.fixture(scope='module', autouse=True)
def memory_cap():
    """Lower the soft address-space limit to the current size + MEMORY_HEADROOM while a fuzz module runs (raised
    back after it: the other tests run without it)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = _vm_size() + MEMORY_HEADROOM
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield cap
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


@pytest.fixture(scope='module')
def fuzz_context():
    """A private rclpy Context on a domain of its own (``FUZZ_ROS_DOMAIN_ID`` or a fresh one): the fuzz messages
    and the test's /clock reach no other test's nodes."""
    import rclpy
    from rostest_util import fresh_domain_id

    domain = int(os.environ.get('FUZZ_ROS_DOMAIN_ID') or fresh_domain_id())
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        yield context
    finally:
        context.try_shutdown()


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    from fuzz_harness import COUNTS

    if COUNTS['messages'] or COUNTS['parameter_sets']:
        terminalreporter.write_line(
            f'fuzz ({PROFILE} profile): {COUNTS["messages"]} messages and {COUNTS["parameter_sets"]} parameter sets '
            f'tried in {_FUZZ_SECONDS[0]:.0f} s of fuzz tests'
        )
