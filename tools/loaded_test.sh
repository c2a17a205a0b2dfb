#!/usr/bin/env bash
# make test-loaded: the whole suite (the same pytest command as `make pytest`) with every core kept busy.
#
# Starts one busy-looping process per core (nproc), at nice 0 like the suite itself, runs
# `python -m pytest tests`, stops the busy processes however pytest ends (trap on EXIT, INT, TERM)
# and exits with pytest's exit code. Arguments, if any, replace `tests` (e.g. one test file, -x).
# Expects the overlay sourced (the Makefile target does it).
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

CORES="$(nproc)"
BUSY_PIDS=()
PYTEST_PID=''

stop_busy() {
  local pid
  for pid in "${BUSY_PIDS[@]}"; do
    kill "$pid" 2>/dev/null || true
  done
  for pid in "${BUSY_PIDS[@]}"; do
    wait "$pid" 2>/dev/null || true
  done
  BUSY_PIDS=()
}
trap stop_busy EXIT
# pytest runs in the background (its own process group, job control below) and the script waits for it, so that a
# signal is handled at once: pytest gets SIGTERM, then the busy processes stop.
on_signal() {
  if [ -n "$PYTEST_PID" ]; then
    kill -TERM "$PYTEST_PID" 2>/dev/null || true
    wait "$PYTEST_PID" 2>/dev/null || true
  fi
  stop_busy
  exit "$1"
}
trap 'on_signal 130' INT
trap 'on_signal 143' TERM

for _ in $(seq "$CORES"); do
  nice -n 0 bash -c 'while :; do :; done' &
  BUSY_PIDS+=("$!")
done
echo "test-loaded: ${CORES} busy processes (pids ${BUSY_PIDS[*]}) beside the suite"

if [ "$#" -eq 0 ]; then set -- tests; fi
# Job control on: without it bash starts a background job with SIGINT ignored, every process the suite starts
# inherits that, and the tests that stop a launcher or a node with SIGINT would see it ignored.
set -m
python -m pytest "$@" &
PYTEST_PID=$!
wait "$PYTEST_PID"
rc=$?
PYTEST_PID=
stop_busy
echo "test-loaded: pytest exited with ${rc}"
exit "$rc"
