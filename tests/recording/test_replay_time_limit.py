"""The replay check re-solves without the node's wall-clock solver time limit, and skips fallback cycles.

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
    # None: no wall-clock limit at all (the iteration limit is the budget), so machine load cannot cut a solve short.
    assert limits and all(limit is None for limit in limits)
    assert report.ok and report.safety_cycles >= 40 and report.safety_skipped == 0


def test_cycles_the_node_ended_in_a_fallback_are_skipped_and_counted(monkeypatch, capsys):
    """A fallback plan depends on the previous cycle's plan and on the machine, not on the recorded inputs alone:
    such cycles (diagnostic value 'fallback' other than 'none', or an unsolved status in older bags) are not
    re-run. The golden bag's first 5 planner cycles are relabelled as fallbacks (their recorded corrections are
    those of solved plans, so a re-run would pass: only the counts can tell)."""
    from dataclasses import replace

    from nonplanar_safety.recording import bag as bag_module
    from nonplanar_safety.recording import replay

    baseline = check_bag(GOLDEN)
    read = bag_module.read_contract
    relabels = [('fallback', 'shifted'), ('fallback', 'constant'), ('fallback', 'max_braking')]
    relabels += [('status', 'time_limit'), ('status', 'solver_failed')]  # bags recorded without 'fallback'

    def relabel(entry, labels):
        label = next(labels, None)
        if label is None:
            return entry
        values = tuple(kv for kv in entry.values if kv[0] != label[0]) + (label,)
        return replace(entry, values=values)

    def read_relabelled(*args, **kwargs):
        data = read(*args, **kwargs)
        labels = iter(relabels)
        data['diagnostics'] = [
            (t, replace(r, statuses=tuple(
                relabel(st, labels) if st.name == 'safety_node: planner' and 'odom_stamp_ns' in dict(st.values) else st
                for st in r.statuses)))
            for t, r in data['diagnostics']
        ]  # fmt: skip
        return data

    monkeypatch.setattr(replay, 'read_contract', read_relabelled)
    report = check_bag(GOLDEN)
    assert not [m for m in report.mismatches if m.what == 'correction']  # (the EBD part is not concerned here)
    assert report.safety_skipped == 5 and baseline.safety_skipped == 0
    assert report.safety_cycles == baseline.safety_cycles - 5
    replay.main([str(GOLDEN), '--check'])
    assert '5 skipped: fallback plans' in capsys.readouterr().out
