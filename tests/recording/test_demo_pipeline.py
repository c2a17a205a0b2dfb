"""The demo's pipeline on a short case: in-process graph + recorder -> bag -> summary -> figure."""

from __future__ import annotations

import json

import pytest

from nonplanar_bringup.demo import DemoCase, plot_trajectories, run_demo_case, summarize_bag


@pytest.mark.ros
@pytest.mark.slow
def test_short_safety_case_is_recorded_summarized_and_plotted(tmp_path):
    case = DemoCase('short_safety', 'safety system, 2 s', True)
    bag = run_demo_case(case, tmp_path, duration=2.0, compression='zstd')
    summary = summarize_bag(bag)
    json.dumps(summary)  # what summary.json holds
    assert abs(summary['sim_time_s'] - 2.0) <= 0.011  # the last state published is within one 10 ms period
    assert not summary['loss_of_control']
    # 20 m/s towards the U-turn: the safety system brakes from the start (the driver does not).
    assert summary['max_intervention_N'] > 1000.0
    assert summary['min_speed_mps'] < 20.0
    assert summary['max_abs_lateral_offset_m'] < 0.5
    png = tmp_path / 'trajectories.png'
    plot_trajectories(png, 'uturn', [(case, bag, summary)])
    assert png.stat().st_size > 10_000
