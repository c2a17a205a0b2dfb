"""bench_graph's process handling: a node that already exited is reported, not a traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))

import bench_graph


@pytest.mark.multiprocess
def test_stop_reports_a_process_that_exited_before_it_was_stopped():
    proc = subprocess.Popen([sys.executable, '-c', 'raise SystemExit(3)'])
    os.waitid(os.P_PID, proc.pid, os.WEXITED | os.WNOWAIT)  # exited, not reaped: a node failed at start-up
    rc, cpu = bench_graph._stop(proc)
    assert rc == 3
    assert cpu > 0.0


@pytest.mark.multiprocess
def test_stop_interrupts_a_running_process():
    proc = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])
    rc, _ = bench_graph._stop(proc)
    assert rc == -signal.SIGINT


@pytest.mark.multiprocess
def test_wait_for_line_sees_a_line_written_later_and_gives_up_after_its_deadline(tmp_path, capsys):
    log = tmp_path / 'monitor.log'
    writer = subprocess.Popen(
        [sys.executable, '-c', f'import time; time.sleep(0.3); open({str(log)!r}, "w").write("monitor matched\\n")']
    )
    try:
        assert bench_graph._wait_for_line(log, 'monitor matched', 10.0)
    finally:
        writer.wait(5)
    assert not bench_graph._wait_for_line(log, 'never written', 0.2)
    assert 'starting anyway' in capsys.readouterr().out


def test_median_run_reports_the_middle_run_and_meets_the_target_only_if_every_run_was_healthy():
    def run(rtf, healthy=True):
        return {'real_time_factor': rtf, 'healthy': healthy, 'wall_seconds': 10.0 / rtf}

    m = bench_graph.median_run([run(2.6), run(1.8), run(2.2)])
    assert m['real_time_factor'] == 2.2 and m['wall_seconds'] == 10.0 / 2.2  # that run's own record
    assert m['runs_real_time_factor'] == [2.6, 1.8, 2.2] and m['meets_target'] and m['all_runs_healthy']
    assert bench_graph.median_run([run(2.6), run(1.9)])['real_time_factor'] == 1.9  # even count: the lower one
    assert not bench_graph.median_run([run(1.8), run(1.9), run(1.95)])['meets_target']  # median under 2x
    unhealthy = bench_graph.median_run([run(2.6), run(2.5, healthy=False), run(2.4)])
    assert unhealthy['real_time_factor'] == 2.5 and not unhealthy['meets_target']  # one run lost the planner's rate
