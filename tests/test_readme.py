"""README is the user's entry point: it must match what the repository does."""

from __future__ import annotations

import re
from pathlib import Path

from nonplanar_msgs_py import TOPICS

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()


def test_ci_runs_exactly_the_readme_test_command():
    commands = re.findall(r'^make (\w+)\s', README, flags=re.M)
    assert commands[:2] == ['demo', 'test'], commands
    ci = [line for line in (ROOT / '.ci' / 'run').read_text().splitlines() if line and not line.startswith('#')]
    assert ci[-1].strip() == 'make test'


def test_readme_topic_table_lists_every_topic_of_the_contract():
    for spec in TOPICS.values():
        assert f'| `{spec.name}` |' in README, spec.name


def test_readme_names_the_python_version_chosen_by_setup():
    assert 'Python 3.12' in README and 'Python 3.11' in README
