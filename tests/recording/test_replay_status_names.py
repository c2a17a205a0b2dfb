"""``nonplanar-replay --check`` finds the planner / EBD cycles by status name: the nodes' fully qualified names
under ``--namespace`` (``/ego/safety_node: planner``), and the bare names older bags hold (the golden bags).

The golden bag is copied into ``tmp_path`` with its diagnostics renamed as the nodes name them now, and with a
decoy copy of every planner / EBD status under ``/ego2`` whose values would not reproduce the recorded outputs
(another vehicle's statuses on the same /diagnostics): the check must take the ``/ego`` ones only.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message, serialize_message

from nonplanar_msgs_py import DiagnosticReport
from nonplanar_safety.recording.bag import BagWriter, bag_info, read_raw
from nonplanar_safety.recording.replay import check_bag, main, status_names

GOLDEN = Path(__file__).resolve().parents[1] / 'data' / 'golden_uturn_nonplanar.mcap'
LEGACY = ('safety_node: planner', 'ebd_node: allocation')
#: Decoy values: a driver brake force 5 kN off for the planner (the re-plan would differ by far more than the 1 N
#: tolerance) and a target force 5 kN off for the EBD (wheel torques far beyond 0.5 N m).
DECOY_VALUES = {'b_nominal_N': '-5000.0', 'target_N': '-5000.0'}


def _renamed(report: DiagnosticReport) -> DiagnosticReport:
    """The report as the nodes publish it now (``/ego/<node>: <component>``), plus an ``/ego2`` decoy of each
    planner / EBD status."""
    statuses = []
    for st in report.statuses:
        statuses.append(replace(st, name=f'/ego/{st.name}', hardware_id='ci-box:/ego'))
        if st.name in LEGACY:
            values = tuple((k, DECOY_VALUES.get(k, v)) for k, v in st.values)
            statuses.append(replace(st, name=f'/ego2/{st.name}', hardware_id='ci-box:/ego2', values=values))
    return replace(report, statuses=tuple(statuses))


@pytest.fixture(scope='module')
def renamed_bag(tmp_path_factory):
    src, dst = GOLDEN, tmp_path_factory.mktemp('names') / 'renamed.mcap'
    writer = BagWriter(dst)
    for name, t in bag_info(src).topics.items():
        writer.add_topic(name, t.msg_type, [])
    for name, msgs in sorted(read_raw(src).items()):
        for m in msgs:
            data = m.data
            if name == '/diagnostics':
                report = DiagnosticReport.from_msg(deserialize_message(m.data, DiagnosticArray))
                data = serialize_message(_renamed(report).to_msg())
            writer.write(name, data, m.log_time_ns, m.publish_time_ns)
    writer.close()
    return dst


def test_status_names_are_the_fully_qualified_and_the_legacy_name():
    assert status_names('/ego', 'safety_node', 'planner') == ('/ego/safety_node: planner', 'safety_node: planner')
    assert status_names('ego2/', 'ebd_node', 'allocation')[0] == '/ego2/ebd_node: allocation'
    assert status_names('/', 'safety_node', 'planner')[0] == '/safety_node: planner'


def test_a_bag_with_the_new_names_checks_like_the_legacy_one_and_ignores_another_namespace(renamed_bag, capsys):
    legacy = check_bag(GOLDEN)
    report = check_bag(renamed_bag)
    # The same cycles are found and checked (the decoys, which would be mismatches, are not among them).
    assert report.ok, report.mismatches[:3]
    assert legacy.ok and legacy.safety.checked >= 40 and legacy.ebd.checked >= 200, (legacy.safety, legacy.ebd)
    # Exact, max errors included: the same messages re-solved in this process, on this CPU, in the same order.
    assert (report.safety, report.ebd) == (legacy.safety, legacy.ebd)
    assert main([str(renamed_bag), '--check']) == 0
    assert capsys.readouterr().out.splitlines()[-1] == 'OK: the recomputed outputs match the recording'


def test_the_decoys_would_fail_the_check(renamed_bag, monkeypatch):
    """Shows the decoys do what they are for: read as if they were /ego's, the cycles mismatch."""
    from nonplanar_safety.recording import replay

    monkeypatch.setattr(replay, 'status_names', lambda ns, node, c: (f'/ego2/{node}: {c}',))
    report = check_bag(renamed_bag)
    assert not report.ok and {m.what for m in report.mismatches} == {'correction', 'wheel torque'}
