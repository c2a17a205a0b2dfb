"""Stopping node processes: SIGINT, then a stack dump and SIGTERM, then SIGKILL (launcher.stop_processes)."""

from __future__ import annotations

import selectors
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from nonplanar_bringup.launcher import stop_processes

pytestmark = pytest.mark.multiprocess

# A child that ignores SIGINT (a node whose shutdown hangs), dumps its stacks on SIGUSR1 and, unless told
# otherwise, exits 0 on SIGTERM.
_STUBBORN = textwrap.dedent(
    """
    import faulthandler, signal, sys
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    if sys.argv[1] == 'ignore-term':
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    else:
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    print('ready', flush=True)
    while True:
        signal.pause()
    """
)


def _read_until(proc: subprocess.Popen, stream, token: str, timeout_s: float) -> str:
    """Lines of ``stream`` until one contains ``token`` (or EOF / timeout); returns what was read."""
    sel = selectors.DefaultSelector()
    sel.register(stream, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout_s
    out = []
    try:
        while time.monotonic() < deadline:
            if not sel.select(timeout=max(0.0, deadline - time.monotonic())):
                break
            line = stream.readline()
            if not line:
                break
            out.append(line)
            if token in line:
                break
    finally:
        sel.close()
    return ''.join(out)


def _stubborn(mode: str) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, '-c', _STUBBORN, mode], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert 'ready' in _read_until(proc, proc.stdout, 'ready', 20.0)
    return proc


def test_stuck_process_gets_a_stack_dump_then_a_clean_sigterm(caplog):
    proc = _stubborn('exit-on-term')
    try:
        with caplog.at_level('WARNING'):
            codes = stop_processes([proc], timeout_s=0.5, term_timeout_s=10.0)
        assert codes == [0]  # SIGTERM ended it through its handler
        err = proc.stderr.read()
        assert 'Thread 0x' in err or 'Current thread' in err, err  # faulthandler's dump of every thread
        assert 'after SIGINT' in caplog.text
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def test_process_ignoring_sigterm_is_killed():
    proc = _stubborn('ignore-term')
    try:
        assert stop_processes([proc], timeout_s=0.3, term_timeout_s=0.3) == [-signal.SIGKILL]
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def test_node_main_dumps_stacks_on_sigusr1_and_keeps_running():
    """run_node registers faulthandler on SIGUSR1: the node prints where every thread is and stays up."""
    script = textwrap.dedent(
        """
        import rclpy.node
        from nonplanar_safety.nodes.runtime import run_node
        raise SystemExit(run_node(lambda: rclpy.node.Node('stack_probe'), [], lambda n: print('ready', flush=True)))
        """
    )
    proc = subprocess.Popen([sys.executable, '-c', script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert 'ready' in _read_until(proc, proc.stdout, 'ready', 30.0)
        dump, deadline = '', time.monotonic() + 20.0
        while 'spin' not in dump and time.monotonic() < deadline:  # until the main thread is in rclpy.spin
            proc.send_signal(signal.SIGUSR1)
            dump = _read_until(proc, proc.stderr, 'spin', 1.0)
        assert 'spin' in dump, dump
        assert proc.poll() is None  # still running
        assert stop_processes([proc], timeout_s=10.0) == [0]
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def test_node_teardown_that_hangs_is_bounded():
    """A node whose destroy_node never returns still ends after SIGINT: stacks dumped, exit code 1."""
    script = textwrap.dedent(
        """
        import threading
        import rclpy.node
        from nonplanar_safety.nodes.runtime import run_node

        class Stuck(rclpy.node.Node):
            def destroy_node(self):
                threading.Event().wait()  # never returns, as a middleware deadlock would

        ready = lambda n: print('ready', flush=True)
        raise SystemExit(run_node(lambda: Stuck('stuck_probe'), [], ready, teardown_timeout_s=0.5))
        """
    )
    proc = subprocess.Popen([sys.executable, '-c', script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert 'ready' in _read_until(proc, proc.stdout, 'ready', 30.0)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20.0)
        assert proc.returncode == 1
        assert 'Timeout' in err and 'destroy_node' in err, err
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
