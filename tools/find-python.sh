#!/usr/bin/env bash
# Print the path of a Python 3.12 (preferred: the ros:jazzy image's version) or 3.11 interpreter.
# Honours $PYTHON if set. Looks on PATH first, then in pyenv's versions folder.
set -euo pipefail
ok() { "$1" -c 'import sys, venv; sys.exit(0 if sys.version_info[:2] in ((3, 12), (3, 11)) else 1)' >/dev/null 2>&1; }
if [ -n "${PYTHON:-}" ]; then
  ok "$PYTHON" && { command -v "$PYTHON"; exit 0; }
  echo "find-python: \$PYTHON=$PYTHON is not a working Python 3.11/3.12" >&2; exit 1
fi
pyenv_root="${PYENV_ROOT:-$HOME/.pyenv}"
for minor in 12 11; do
  for cand in "python3.$minor" "$pyenv_root"/versions/3.$minor*/bin/python3.$minor; do
    if command -v "$cand" >/dev/null 2>&1 && ok "$cand" \
       && [ "$("$cand" -c 'import sys; print(sys.version_info[1])')" = "$minor" ]; then
      "$cand" -c 'import sys; print(sys.executable)'; exit 0
    fi
  done
done
echo "find-python: no Python 3.11 or 3.12 found (install one, or set PYTHON=/path/to/python3.12)" >&2
exit 1
