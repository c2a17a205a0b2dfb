"""nonplanar-record as a process under a 1 kHz load: what it loses it reports (log, bag metadata, exit code 1).

Synthetic load: the recorder process is frozen (SIGSTOP) while load_publisher.py publishes its whole
schedule at 1 kHz, with a reader history of 10; after SIGCONT the burst overwrites most of it before the
recorder can take it. The accounting is exact per topic: published = in the bag + reported lost. The same
run without the freeze loses nothing and exits 0. And at SIGINT with a publisher still going the recorder
takes nothing published after the signal and exits within its close budgets (not after the 30 s limit).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from recording_util import FASTDDS_PROFILE, start_recorder, wait_for
from rostest_util import SETUP, fresh_domain_id, stop_process, wait_exit

from nonplanar_msgs_py import TOPICS
from nonplanar_safety.recording.bag import bag_info, read_raw, recover_messages
from nonplanar_safety.recording.recorder import EXIT_LOST, EXIT_OK, LOSS_METADATA

pytestmark = pytest.mark.multiprocess
SCRIPT = Path(__file__).with_name('load_publisher.py')
KEYS = ('odom', 'imu')
RATE_HZ = 1000.0


@pytest.fixture
def dds_env(tmp_path):
    profile = tmp_path / 'fastdds.xml'
    profile.write_text(FASTDDS_PROFILE)
    return fresh_domain_id(), {'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile)}


def _name(key: str) -> str:
    return TOPICS[key].name if TOPICS[key].name.startswith('/') else f'/{TOPICS[key].name}'


def _start_publisher(domain: int, env: dict, duration_s: float) -> subprocess.Popen:
    rates = ' '.join(f'--rate {k}={RATE_HZ:g}' for k in KEYS)
    return subprocess.Popen(
        [
            'bash',
            '--norc',
            '--noprofile',
            '-c',
            f'source {SETUP} && exec python {SCRIPT} --steps --duration {duration_s} {rates}',
        ],
        env={
            'HOME': os.environ.get('HOME', '/tmp'),
            'PATH': '/usr/local/bin:/usr/bin:/bin',
            'ROS_DOMAIN_ID': str(domain),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            **env,
        },
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )


def _next_event(pub: subprocess.Popen) -> dict:
    line = pub.stdout.readline()  # load_publisher bounds its own waits (match/ack timeouts), then prints or exits
    assert line, f'load_publisher exited early (code {pub.wait(10)})'
    return json.loads(line)


def _warm_up_recorded(path: Path) -> bool:
    """The recorder has taken and written (chunk size 1: each message is its own chunk) each topic's warm-up."""
    if not path.exists():
        return False
    msgs = recover_messages(path).messages
    return all(msgs.get(_name(k)) for k in KEYS)


def _run(dds_env, tmp_path, *, freeze: bool, depth: int) -> tuple[dict, int, str, Path]:
    domain, env = dds_env
    path = tmp_path / 'load.mcap'
    args = ['-o', str(path), '--topics', *KEYS, '--chunk-size', '1', '--depth', str(depth)]
    rec = start_recorder(args, domain, env)
    pub = _start_publisher(domain, env, duration_s=1.0)
    try:
        assert _next_event(pub) == {'event': 'warm'}
        # Sequence streams start at the first sample the recorder takes: wait until it took the warm-up.
        assert wait_for(lambda: _warm_up_recorded(path), 20.0), 'warm-up messages not recorded'
        if freeze:
            rec.send_signal(signal.SIGSTOP)
        pub.stdin.write('go\n')
        pub.stdin.flush()
        assert _next_event(pub) == {'event': 'published'}
        if freeze:
            rec.send_signal(signal.SIGCONT)
        report = _next_event(pub)
        assert pub.wait(30) == 0 and report['acked'], report
    finally:
        if freeze:
            rec.send_signal(signal.SIGCONT)
        if pub.poll() is None:
            pub.kill()
        pub.wait(10)
        code, out = stop_process(rec, signal.SIGINT)
    return report['counts'], code, out, path


def test_loss_under_load_is_reported_per_topic_exactly_and_exits_1(dds_env, tmp_path):
    published, code, out, path = _run(dds_env, tmp_path, freeze=True, depth=10)
    info = bag_info(path)
    in_bag = {t: i.message_count for t, i in info.topics.items()}
    meta = info.metadata[LOSS_METADATA]
    lost = json.loads(meta['lost_per_topic'])
    assert set(in_bag) == set(published) == set(lost)
    for name, n in published.items():
        assert lost[name] == n - in_bag[name], f'{name}: published {n}, in the bag {in_bag[name]}, lost {lost[name]}'
    total = sum(lost.values())
    assert total > 0, f'the freeze lost nothing (published {published}, in the bag {in_bag}): no load?'
    assert meta['lost_total'] == str(total) and meta['lost_exact'] == 'true'
    assert code == EXIT_LOST == 1, out
    assert re.search(rf'\[ERROR\].*lost {total} messages: ', out), out
    for name in published:  # per-topic counts in the printed summary
        assert re.search(rf'{re.escape(name)}: {in_bag[name]}( \(lost {lost[name]}\))?\n', out + '\n'), out
    print(f'1 kHz with the recorder frozen: published {published}, in the bag {in_bag}, reported lost {lost}')


def test_the_same_load_without_the_freeze_loses_nothing_and_exits_0(dds_env, tmp_path):
    published, code, out, path = _run(dds_env, tmp_path, freeze=False, depth=10000)
    info = bag_info(path)
    assert {t: i.message_count for t, i in info.topics.items()} == published
    assert info.metadata[LOSS_METADATA]['lost_total'] == '0'
    assert code == EXIT_OK, out
    assert '(lost 0)' in out and '[ERROR]' not in out, out


def test_sigint_stops_taking_messages_at_once_while_the_graph_publishes(dds_env, tmp_path):
    """A publisher goes on at 1 kHz after the signal: the recorder takes nothing sent later, prints, exits."""
    domain, env = dds_env
    path = tmp_path / 'stop.mcap'
    rec = start_recorder(['-o', str(path), '--topics', *KEYS, '--chunk-size', '1'], domain, env)
    pub = _start_publisher(domain, env, duration_s=60.0)
    try:
        assert _next_event(pub) == {'event': 'warm'}
        pub.stdin.write('go\n')
        pub.stdin.flush()
        n_before = 200  # let the recorder write a few hundred messages of the running schedule first
        assert wait_for(lambda: recover_messages(path).message_count >= n_before, 20.0)
        t_signal = time.time_ns()
        rec.send_signal(signal.SIGINT)
        # Bounded by the close budgets (< 1 s); 10 s leaves room for a loaded machine. A recorder
        # draining until the graph goes quiet for 0.2 s would run to its 30 s limit here.
        code, out = wait_exit(rec, 10.0, ' after SIGINT')
        assert pub.poll() is None, 'the publisher must still be running: the recorder stopped on its own'
    finally:
        if pub.poll() is None:
            pub.kill()
        pub.wait(10)
        if rec.poll() is None:
            rec.kill()
            rec.wait(10)
    assert code in (EXIT_OK, EXIT_LOST), out
    assert re.search(r'recorded \d+ messages into ', out), out
    raw = read_raw(path)
    # log_time is the take time. After the signal the recorder only takes what was published before it, for
    # STOP_TAKE_BUDGET_S (0.3 s); 1 s ("close within a second") leaves 0.7 s for the executor round that was
    # running and for the signal's delivery on a loaded machine. A recorder draining until quiet would take messages
    # for 30 s here.
    last = max(m.log_time_ns for msgs in raw.values() for m in msgs)
    assert last - t_signal < 1_000_000_000, f'a message taken {(last - t_signal) / 1e9:.2f} s after the signal'
    assert sum(len(v) for v in raw.values()) >= n_before
