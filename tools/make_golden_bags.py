"""Re-bless the golden bags of tests/data on purpose: `python tools/make_golden_bags.py` (overlay sourced).

Each golden bag is a short recorded drive of the closed-loop graph (sim_node in lockstep, driver,
road map, safety, EBD) holding what `nonplanar-replay --check` needs: the inputs (odometry, IMU,
pedal, road patch, /clock) and the outputs (safety correction, wheel command, diagnostics).
tests/recording/test_replay_golden.py fails when a change moves the recomputed safety output
beyond the tolerances of nonplanar-replay; after an intended change, run this script, look at
`git diff --stat tests/data`, and commit the new bags with a message saying why the output moved.

Small on purpose: a 3 s drive and a narrow, sparse patch (5 m wide, 1.25 m lateral spacing, 5 Hz).
"""

from __future__ import annotations

import sys
from pathlib import Path

from nonplanar_bringup.demo import DemoCase, run_demo_case
from nonplanar_bringup.launcher import use_localhost_dds

ROOT = Path(__file__).resolve().parents[1]
TOPICS = ['odom', 'imu', 'brake_pedal', 'road_patch', 'clock', 'brake_correction', 'wheel_brake_command', 'diagnostics']
PATCH = {'lookahead': 130.0, 'half_width': 2.5, 'resolution_y': 1.25, 'rate_hz': 5.0}
#: The U-turn with a wet patch its road states (mu 0.4 on s 90..110 m): its patches carry the adherence (schema 2).
WET_ROAD = ROOT / 'ros2_ws/src/nonplanar_safety/config/roads/uturn_wet_patch.yaml'
GOLDEN = (
    (DemoCase('golden_uturn_nonplanar', 'approach of the U-turn, nonplanar model', True), 3.0),
    (DemoCase('golden_uturn_planar', 'approach of the U-turn, planar model', True, road_model='planar'), 3.0),
    (DemoCase('golden_uturn_wet', 'approach of the U-turn with a stated wet patch', True, road=str(WET_ROAD)), 3.0),
)


def main(argv: list[str] | None = None) -> int:
    """Re-bless every golden bag, or only the ones named: ``make_golden_bags.py golden_uturn_wet``."""
    names = set(sys.argv[1:] if argv is None else argv)
    use_localhost_dds()
    out = ROOT / 'tests' / 'data'
    out.mkdir(parents=True, exist_ok=True)
    for case, duration in GOLDEN:
        if names and case.name not in names:
            continue
        bag = run_demo_case(
            case,
            out,
            duration=duration,
            overrides={'road_map_node': PATCH},
            topics=TOPICS,
            compression='zstd',
        )
        print(f'{bag.relative_to(ROOT)}: {bag.stat().st_size / 1e6:.2f} MB')
    return 0


if __name__ == '__main__':
    sys.exit(main())
