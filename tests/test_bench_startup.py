"""bench_startup's machinery on one CLI: the console scripts it finds, a --help timing, the result file.

No wall-clock rate is asserted (the machine is shared): a timing is checked for being a measurement (one per
run, positive, the median among them) and ``meets_target`` for following from it. The node timings need DDS
discovery and three node start-ups; ``make bench`` runs them.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))

import bench_startup


def test_console_scripts_are_read_from_every_setup_file():
    scripts = dict(bench_startup.console_scripts())
    # one of each kind, from both packages: node executables, CLIs, the container
    for name in ('safety_node', 'ebd_node', 'nonplanar-envelope', 'nonplanar-record', 'sim_node', 'graph_container'):
        assert name in scripts, sorted(scripts)
    assert scripts['nonplanar-envelope'] == 'nonplanar_safety.cli.envelope_cli:main'
    assert all(target.count(':') == 1 for target in scripts.values()), scripts


@pytest.mark.multiprocess
def test_time_help_measures_each_run_of_a_cli_and_derives_the_verdict_from_the_median():
    r = bench_startup.time_help('nonplanar-launch', runs=3)
    assert r['installed'] and r['ok'], r
    assert len(r['runs_s']) == 3 and all(t > 0.0 for t in r['runs_s']), r
    assert min(r['runs_s']) <= r['median_s'] <= max(r['runs_s'])
    assert r['cpu_median_s'] > 0.0  # the child's own CPU time, from wait4
    assert r['meets_target'] == (r['median_s'] < bench_startup.HELP_TARGET_S)


def test_time_help_reports_a_missing_script_and_one_that_prints_no_usage(tmp_path, monkeypatch):
    fake = tmp_path / 'fake-cli'
    fake.write_text('#!/bin/sh\necho "no help here"\n')
    fake.chmod(0o755)
    monkeypatch.setenv('PATH', f'{tmp_path}{os.pathsep}{os.environ["PATH"]}')
    r = bench_startup.time_help('fake-cli', runs=2)
    assert not r['ok'] and not r['meets_target'] and 'no usage line' in r['problem'], r
    assert len(r['runs_s']) == 1  # stops at the first bad run
    missing = bench_startup.time_help('no-such-console-script-here', runs=2)
    assert missing == {
        'name': 'no-such-console-script-here',
        'installed': False,
        'ok': False,
        'meets_target': False,
        'problem': 'not installed',
    }


def test_time_help_stops_a_program_that_does_not_end_after_its_bound(tmp_path, monkeypatch):
    """A --help that starts the program instead (a node spinning) is killed at HELP_TIMEOUT_S, not waited for."""
    hang = tmp_path / 'hanging-cli'
    hang.write_text('#!/bin/sh\nexec sleep 60\n')
    hang.chmod(0o755)
    monkeypatch.setenv('PATH', f'{tmp_path}{os.pathsep}{os.environ["PATH"]}')
    monkeypatch.setattr(bench_startup, 'HELP_TIMEOUT_S', 0.5)
    r = bench_startup.time_help('hanging-cli', runs=3)
    assert not r['ok'] and 'did not exit within 0.5 s' in r['problem'], r
    assert r['runs_s'] == [] and r['median_s'] is None


@pytest.mark.multiprocess
def test_main_writes_the_result_file_and_prints_the_table(tmp_path, capsys):
    out = tmp_path / 'startup.json'
    assert bench_startup.main(['--no-nodes', '--only', 'nonplanar-launch', '--runs', '1', '--out', str(out)]) == 0
    result = json.loads(out.read_text())
    assert [r['name'] for r in result['help']] == ['nonplanar-launch'] and result['nodes'] == []
    assert result['meets_target'] == result['help'][0]['meets_target']
    assert result['help_target_s'] == bench_startup.HELP_TARGET_S
    printed = capsys.readouterr().out
    assert 'nonplanar-launch' in printed and str(out) in printed
