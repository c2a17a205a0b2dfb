"""The replay check re-solves without the node's wall-clock solver time limit.

With the node's 0.05 s limit, 8 of 30 checks of the clean golden bag reported 1-3 mismatches
(recomputed -14710 N, the maximum-braking fallback of a solve cut short) on a 2-core machine at
load average ~9; with the limit lifted, 0 of 25.
"""

from __future__ import annotations

from pathlib import Path

from nonplanar_safety import planner
from nonplanar_safety.recording.replay import check_bag

GOLDEN = Path(__file__).resolve().parents[1] / 'data' / 'golden_uturn_nonplanar.mcap'


def test_the_check_re_solves_without_the_nodes_wall_clock_time_limit(monkeypatch):
    limits = []

    class RecordingPlanner(planner.BrakingPlanner):
        def __init__(self, vehicle, stage_config, settings, *args, **kwargs):
            limits.append(settings.time_limit)
            super().__init__(vehicle, stage_config, settings, *args, **kwargs)

    monkeypatch.setattr(planner, 'BrakingPlanner', RecordingPlanner)
    report = check_bag(GOLDEN)
    # >= 1 s: 20x the node's 0.05 s and ~300x a re-solve (~3 ms), so machine load cannot cut a solve short.
    assert limits and min(limits) >= 1.0
    assert report.ok and report.safety_cycles >= 40
