"""`make bench`: run every benchmark of bench/ in turn, collect their JSON, write BENCHMARKS.md.

Each bench/bench_*.py writes its own machine-readable result to out/bench/<name>.json and prints
a human-readable summary; this runner stores the run in out/bench/summary.json and renders the
printed summaries, with the date, machine and exit codes, into BENCHMARKS.md. A failing benchmark
makes the run fail (exit code 1) after the others have run.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / 'out' / 'bench'


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    scripts = sorted((ROOT / 'bench').glob('bench_*.py'))
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    results, failed = {}, []
    for script in scripts:
        name = script.stem.removeprefix('bench_')
        print(f'== {script.name}', flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, str(script)], cwd=ROOT, env=env, capture_output=True, text=True)
        seconds = time.perf_counter() - t0
        sys.stdout.write(proc.stdout)
        if proc.returncode != 0:
            sys.stdout.write(proc.stderr)
            failed.append(script.name)
        results[name] = {
            'script': f'bench/{script.name}',
            'returncode': proc.returncode,
            'seconds': round(seconds, 2),
            'result_file': f'out/bench/{name}.json' if (OUT / f'{name}.json').exists() else None,
            'stdout': proc.stdout,
        }
    stamp = datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC')
    machine = f'{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}'
    (OUT / 'summary.json').write_text(json.dumps({'date': stamp, 'machine': machine, 'runs': results}, indent=2))
    lines = [
        '# Benchmarks',
        '',
        f'Produced by `make bench` (bench/run_all.py) on {stamp}, {machine}. Raw results: out/bench/*.json.',
        'Figures vary with the load on the shared 2-core machine; ratios are measured within one run.',
        '',
    ]
    for name, r in results.items():
        status = 'ok' if r['returncode'] == 0 else f'FAILED (exit {r["returncode"]})'
        lines += [f'## {name} ({r["script"]}, {r["seconds"]} s, {status})', '', '```', r['stdout'].rstrip(), '```', '']
    (ROOT / 'BENCHMARKS.md').write_text('\n'.join(lines))
    print(f'wrote {OUT / "summary.json"} and BENCHMARKS.md')
    if failed:
        print('benchmarks failed: ' + ', '.join(failed), file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
