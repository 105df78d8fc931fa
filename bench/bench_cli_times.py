"""
Wall times a user meets on the command line: ``--help``, the quick demo, setup from a fresh clone.

The figures docs/cli.md, docs/experiments.md and docs/install.md quote come
from this script's output (it prints the command it timed with each figure)::

    python bench/bench_cli_times.py                 # --help of every executable, the quick demo
    python bench/bench_cli_times.py --setup         # also: git clone + tools/setup.sh, fresh venv
    python bench/bench_cli_times.py --help-runs 10  # more --help runs per executable

Run after ``tools/setup.sh && source tools/env.sh``.  It prints, and asserts
nothing: a benchmark, not a test.  The machine's load average is printed
with the figures, since the machine these are taken on is shared.
"""
import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from typing import List, Sequence

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
INSTALLED = os.path.join(REPO, 'install', 'sma_control', 'lib', 'sma_control')


def timed(cmd: Sequence[str], cwd: str = None, env=None) -> float:
    """Run ``cmd`` (output discarded); return its wall time [s]; exit if it fails."""
    start = time.monotonic()
    res = subprocess.run(list(cmd), cwd=cwd, env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    wall = time.monotonic() - start
    if res.returncode != 0:
        sys.exit(f'{" ".join(cmd)} failed ({res.returncode}): {res.stderr[-2000:]}')
    return wall


def load() -> str:
    """Return the 1-minute load average and the core count, for the record."""
    return f'load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores'


def executables() -> List[str]:
    """Return the installed console scripts of the package."""
    sys.path.insert(0, REPO)
    from sma_control.rosutil import cli
    return sorted(cli.console_scripts())


def bench_help(runs: int) -> None:
    """Time ``<exe> --help`` ``runs`` times per executable (an empty folder as cwd)."""
    print(f'--help, {runs} runs each ({load()}):')
    everything = []
    with tempfile.TemporaryDirectory() as scratch:
        for exe in executables():
            cmd = [os.path.join(INSTALLED, exe), '--help']
            walls = [timed(cmd, cwd=scratch) for _ in range(runs)]
            everything += walls
            print(f'  {exe:12s} min {min(walls):.2f} s, median {statistics.median(walls):.2f} s, '
                  f'max {max(walls):.2f} s   ({" ".join(cmd[-1:])})')
    print(f'  all: {min(everything):.2f}-{max(everything):.2f} s, median '
          f'{statistics.median(everything):.2f} s   (install/sma_control/lib/sma_control/<exe> '
          f'--help)')


def bench_demo(runs: int) -> None:
    """Time the quick demo on one preset over DDS (the documented smoke test)."""
    walls = []
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as scratch:
            cmd = [os.path.join(INSTALLED, 'demo'), '--ros-args', '-p', 'quick:=true',
                   '-p', 'presets:=[paper_rig]', '-p', f'output_dir:={scratch}/out']
            walls.append(timed(cmd, cwd=scratch))
    print(f'demo quick:=true presets:=[paper_rig] (engine dds), {runs} runs: '
          f'{", ".join(f"{w:.1f} s" for w in walls)} ({load()})')


def bench_setup() -> None:
    """Time ``git clone`` + ``tools/setup.sh`` with a venv of its own (pip install included)."""
    with tempfile.TemporaryDirectory() as scratch:
        clone = os.path.join(scratch, 'sma_control')
        t_clone = timed(['git', 'clone', '--quiet', REPO, clone])
        env = {k: v for k, v in os.environ.items()
               if k not in ('SMA_VENV', 'VIRTUAL_ENV', 'AMENT_PREFIX_PATH', 'PYTHONPATH')}
        venv_bin = os.path.join(os.environ.get('VIRTUAL_ENV', '/nonexistent'), 'bin')
        env['PATH'] = os.pathsep.join(p for p in env.get('PATH', '').split(os.pathsep)
                                      if p != venv_bin)
        t_setup = timed([os.path.join(clone, 'tools', 'setup.sh')], cwd=clone, env=env)
        t_again = timed([os.path.join(clone, 'tools', 'setup.sh')], cwd=clone, env=env)
    print(f'fresh clone: git clone {t_clone:.1f} s; tools/setup.sh {t_setup:.1f} s (venv, '
          f'pip install -r requirements.txt, colcon build); a second tools/setup.sh '
          f'{t_again:.1f} s ({load()})')


def main(argv: Sequence[str] = None) -> None:
    """Parse the options and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--help-runs', type=int, default=5)
    parser.add_argument('--demo-runs', type=int, default=2)
    parser.add_argument('--setup', action='store_true',
                        help='also time a fresh clone and its tools/setup.sh (downloads '
                             'the pinned wheels: minutes, and network)')
    args = parser.parse_args(argv)
    bench_help(args.help_runs)
    if args.demo_runs:
        bench_demo(args.demo_runs)
    if args.setup:
        bench_setup()


if __name__ == '__main__':
    main()
