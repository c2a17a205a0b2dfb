"""``nonplanar-replay --check`` on bags that do not hold the whole run: started late, cut at the end, wrong namespace.

The golden bag (a 3 s lockstep run recorded from t = 0) is copied into ``tmp_path`` and changed there: topics
thinned at the start or the end (a recorder that matched a topic late, a recording cut short), bytes cut in the
middle of a chunk (a file cut short) or before the summary (a recorder killed with SIGKILL), topics renamed to
another namespace. The expected counts are found from the bag's own diagnostics, independently of the check.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import pytest
from mcap.records import Chunk, DataEnd
from mcap.stream_reader import StreamReader

from nonplanar_msgs_py import DiagnosticReport, ImuSample, OdometryState, WheelBrakeCommand
from nonplanar_safety.recording.bag import BagWriter, bag_info, read_contract, read_raw
from nonplanar_safety.recording.replay import PROGRESS_EVERY, SETTLE_TIME_CONSTANTS, check_bag, main

GOLDEN = Path(__file__).resolve().parents[1] / 'data' / 'golden_uturn_nonplanar.mcap'
ODOM, IMU, COMMAND = '/ego/odom', '/ego/imu', '/ego/ebd/brake_command'
#: The shipped ebd.yaml's gyro_derivative_time_constant [s] (the EBD check's settling window is a multiple of it).
GYRO_TAU = 0.04


def _rewrite(src: Path, dst: Path, keep=lambda topic, i, n: True, rename=lambda topic: topic) -> None:
    """Copy ``src`` to ``dst`` (a fresh, CRC-valid bag): message ``i`` of ``n`` on a topic kept if ``keep`` says so."""
    info = bag_info(src)
    writer = BagWriter(dst)
    for name, t in info.topics.items():
        writer.add_topic(rename(name), t.msg_type, [])
    raw = read_raw(src)
    for name, msgs in sorted(raw.items()):
        for i, m in enumerate(msgs):
            if keep(name, i, len(msgs)):
                writer.write(rename(name), m.data, m.log_time_ns, m.publish_time_ns)
    writer.close()


def _cycles(bag: Path, name: str) -> list[dict]:
    """The values of every ``name`` diagnostic in the bag."""
    data = read_contract(bag, {'diagnostics': DiagnosticReport})['diagnostics']
    return [dict(st.values) for _, r in data for st in r.statuses if st.name == name]


def _one_line_error(err: str, path: Path) -> str:
    assert 'Traceback' not in err
    assert err.count('\n') == 1 and err.endswith('\n'), err
    assert err.startswith('nonplanar-replay: ') and str(path) in err, err
    return err.strip()


def _chunks(data: bytes) -> list[tuple[int, int]]:
    """(start, end) file offsets of every top-level chunk record of a clean MCAP file (mcap's stream reader)."""
    stream, start, out = io.BytesIO(data), 8, []
    for rec in StreamReader(stream, emit_chunks=True).records:
        if isinstance(rec, Chunk):
            out.append((start, stream.tell()))
        if isinstance(rec, DataEnd):
            out.append((start, -1))  # marks where the data section ends
        start = stream.tell()
    return out


@pytest.fixture(scope='module')
def clean():
    return check_bag(GOLDEN)


def test_a_bag_whose_topics_start_late_and_end_early_skips_and_counts_those_cycles(tmp_path, capsys, clean):
    """First 30 odometry and 50 IMU messages and the last 20 wheel commands not in the bag.

    Planning cycles whose odometry predates the first recorded one and EBD cycles whose IMU sample predates
    the first recorded one are skipped as 'before start', EBD cycles past the last recorded command as
    'after end'; every other cycle is checked against the unchanged tolerances. The EBD's derivative filter
    starts fresh at the first checked cycle: the cycles within SETTLE_TIME_CONSTANTS time constants of it
    are reported apart.
    """
    bag = tmp_path / 'late.mcap'
    drop_start = {ODOM: 30, IMU: 50}

    def keep(topic, i, n):
        return i >= drop_start.get(topic, 0) and not (topic == COMMAND and i >= n - 20)

    _rewrite(GOLDEN, bag, keep)
    codecs = {'odom': OdometryState, 'imu': ImuSample, 'wheel_brake_command': WheelBrakeCommand}
    kept = read_contract(bag, codecs, '/ego')
    first_odom = min(v.stamp_ns for _, v in kept['odom'])
    first_imu = min(v.stamp_ns for _, v in kept['imu'])
    last_command = max(v.stamp_ns for _, v in kept['wheel_brake_command'])  # stamped with its IMU sample
    planner = [v for v in _cycles(bag, 'safety_node: planner') if 'odom_stamp_ns' in v]
    ebd = [int(v['imu_stamp_ns']) for v in _cycles(bag, 'ebd_node: allocation') if 'imu_stamp_ns' in v]
    want_safety_before = sum(int(v['odom_stamp_ns']) < first_odom for v in planner)
    want_ebd_before = sum(s < first_imu for s in ebd)
    want_ebd_after = sum(s > last_command for s in ebd)
    report = check_bag(bag)
    assert report.ok, report.mismatches
    assert report.safety.before_start == want_safety_before > 0
    assert report.safety.checked == clean.safety.checked - want_safety_before
    # One EBD cycle per IMU sample: the 50 dropped samples are the 50 skipped cycles (the first cycle of the
    # run may be a static-load one, which uses no sample: +-1).
    assert report.ebd.before_start == want_ebd_before and abs(want_ebd_before - 50) <= 1
    assert report.ebd.after_end == want_ebd_after and abs(want_ebd_after - 20) <= 1
    # 100 Hz IMU: 5 time constants of 0.04 s are 20 samples.
    assert report.ebd.settling == math.ceil(SETTLE_TIME_CONSTANTS * GYRO_TAU / 0.01)
    compared = report.ebd.checked + report.ebd.settling
    assert compared + want_ebd_before + want_ebd_after == clean.ebd.checked + clean.ebd.settling
    assert main([str(bag), '--check']) == 0
    out = capsys.readouterr().out
    assert f'wheel torque: {want_ebd_before} cycles skipped before the first one whose inputs are all in the bag' in out
    assert f'the first {report.ebd.settling} cycles compared' in out and 'not counted as mismatches' in out


def test_the_summary_table_has_one_row_per_output(capsys, clean):
    assert main([str(GOLDEN), '--check']) == 0
    lines = capsys.readouterr().out.splitlines()
    header = lines[0].split()
    assert header[:2] == ['output', 'checked'] and header[-2:] == ['tolerance', 'verdict']
    rows = {line.split('  ')[0].strip(): line.split() for line in lines[1:3]}
    assert rows['safety correction'][2] == str(clean.safety.checked) and rows['safety correction'][-1] == 'OK'
    assert rows['wheel torque'][2] == str(clean.ebd.checked) and rows['wheel torque'][-1] == 'OK'
    assert lines[-1] == 'OK: the recomputed outputs match the recording'


def test_an_input_missing_inside_the_recording_is_exit_2_naming_it(tmp_path, capsys):
    bag = tmp_path / 'gap.mcap'
    _rewrite(GOLDEN, bag, lambda topic, i, n: not (topic == ODOM and i == 150))
    missing = read_contract(GOLDEN, {'odom': OdometryState}, '/ego')['odom'][150][1]
    assert main([str(bag), '--check']) == 2
    line = _one_line_error(capsys.readouterr().err, bag)
    assert f'used {ODOM} stamped {missing.stamp_ns} ns, which the bag does not hold although it records' in line


def test_a_bag_cut_in_the_middle_of_a_chunk_checks_its_complete_chunks(tmp_path, capsys, clean):
    data = GOLDEN.read_bytes()
    chunks = [c for c in _chunks(data) if c[1] > 0]
    start, end = chunks[-1]
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[: (start + end) // 2])
    report = check_bag(cut)
    assert report.ok and f'ends inside a chunk record at offset {start}' in report.truncated
    # What the complete chunks hold is checked; the cycles whose output was in the lost chunk are 'after end'.
    assert 0 < report.safety.checked < clean.safety.checked and 0 < report.ebd.checked < clean.ebd.checked
    planner = [v for v in _cycles(GOLDEN, 'safety_node: planner') if 'odom_stamp_ns' in v]
    assert report.safety.checked + report.safety.after_end <= len(planner)
    assert main([str(cut), '--check']) == 0
    out = capsys.readouterr().out
    assert out.startswith(f'truncated: cut.mcap ({len(data[: (start + end) // 2])} bytes) has no footer and ends')


def test_a_bag_without_its_summary_is_checked_whole(tmp_path, clean):
    """What a recorder killed after writing its last chunk leaves: every chunk, no summary, no footer."""
    data = GOLDEN.read_bytes()
    data_end = next(start for start, end in _chunks(data) if end < 0)
    bag = tmp_path / 'no_summary.mcap'
    bag.write_bytes(data[:data_end])
    report = check_bag(bag)
    assert report.ok and 'no footer and ends after a complete record' in report.truncated
    # Exact, max errors included: both replays re-solve the same messages in this process, on this CPU, in the same
    # order, so the arithmetic is the same (only a replay against a recording from another CPU differs, ~1e-5 N).
    assert (report.safety, report.ebd) == (clean.safety, clean.ebd)


def test_a_damaged_chunk_of_a_bag_without_its_summary_is_still_exit_2(tmp_path, capsys):
    data = bytearray(GOLDEN.read_bytes())
    chunks = [c for c in _chunks(bytes(data)) if c[1] > 0]
    start, end = chunks[0]
    data[end - 10] ^= 0x01  # inside chunk 0's compressed bytes: only its CRC (or zstd) can tell
    data_end = next(s for s, e in _chunks(GOLDEN.read_bytes()) if e < 0)
    bag = tmp_path / 'damaged.mcap'
    bag.write_bytes(bytes(data[:data_end]))
    assert main([str(bag), '--check']) == 2
    line = _one_line_error(capsys.readouterr().err, bag)
    assert f'chunk at offset {start} is corrupt' in line


def test_a_wrong_namespace_gives_one_line_naming_the_namespace_found(tmp_path, capsys):
    bag = tmp_path / 'ego2.mcap'
    _rewrite(GOLDEN, bag, rename=lambda t: t.replace('/ego/', '/ego2/'))
    assert main([str(bag), '--check']) == 2
    out, err = capsys.readouterr()
    line = _one_line_error(err, bag)
    assert out == '' and 'nothing to check' in line and 'no messages on /ego/odom' in line
    assert 'the bag holds /ego2/ebd/brake_command, /ego2/imu, /ego2/odom' in line
    assert line.endswith('try --namespace /ego2')
    assert main([str(bag), '--check', '--namespace', '/ego2']) == 0


def test_progress_is_reported_every_n_cycles_and_at_the_end(capsys):
    calls = []
    report = check_bag(GOLDEN, progress=lambda done, total: calls.append((done, total)))
    total = calls[-1][1]
    assert calls[-1] == (total, total) and total >= report.safety.checked + report.ebd.checked
    assert [d for d, _ in calls[:-1]] == list(range(PROGRESS_EVERY, total, PROGRESS_EVERY))
    # No progress line when stderr is not a terminal (pytest's capture is not one).
    assert main([str(GOLDEN), '--check']) == 0
    assert capsys.readouterr().err == ''


def test_a_damaged_magic_after_the_footer_is_exit_2_not_a_truncation(tmp_path, capsys):
    """A file that ends in its footer but with a flipped trailing magic is damaged, not cut short."""
    data = bytearray(GOLDEN.read_bytes())
    data[-1] ^= 0x01
    bag = tmp_path / 'magic.mcap'
    bag.write_bytes(bytes(data))
    assert main([str(bag), '--check']) == 2
    out, err = capsys.readouterr()
    assert out == '' and 'the magic after the footer at offset' in _one_line_error(err, bag)
