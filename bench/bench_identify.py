"""
Identification speed: the 27-structure search, and the whole pipeline on a 1-hour 1 kHz bag.

    python bench/bench_identify.py [--bag /tmp/sma_bench_1h_1khz] [--storage mcap]

1. SRIV over {1,1,1}..{3,3,3} on 4047 samples (the paper's data size):
   best and median of 5 runs.
2. A synthetic bag of one hour at 1 kHz (3.6 million force, current and
   current_command messages; a TVP wire with u = I^2 and measurement noise)
   is written once (kept for later runs), then the installed ``identify``
   runs on it as a user would (both inputs, table, parameter file, report
   with plots); the script prints its wall time and peak resident memory
   (``wait4`` rusage of the child).
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import benchlib  # noqa: F401  (DDS isolation)
from sma_control.core.model import ModelUnits, TvpModel
from sma_control.ident.bag_io import FLOAT_TYPE, FORCE_TYPE, typestore
from sma_control.ident.excitation import prs_levels
from sma_control.ident.structure_search import search

RATE = 1000.0
SAMPLES = 3_600_000


def bench_search() -> None:
    from scipy.signal import lfilter
    u = prs_levels(4047, [0.0, 0.25, 0.5, 0.75, 1.0], 20, 100, seed=3)
    y = lfilter([0.0, 0.0284], [1.0, -0.9656], u)
    y = y + np.random.default_rng(0).normal(0.0, 0.02, len(u))
    times = []
    for _ in range(5):
        t = time.perf_counter()
        rows = search(y, u)
        times.append(time.perf_counter() - t)
    print(f'structure search, {len(rows)} structures on 4047 samples: '
          f'best {min(times):.3f} s, median {float(np.median(times)):.3f} s')


def _wrench_template(frame: str = 'load_cell') -> bytes:
    ts = typestore()
    t = ts.types
    msg = t[FORCE_TYPE](
        header=t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=0, nanosec=0),
                                        frame_id=frame),
        wrench=t['geometry_msgs/msg/Wrench'](force=t['geometry_msgs/msg/Vector3'](
            x=0.0, y=0.0, z=0.0), torque=t['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)))
    return bytes(ts.serialize_cdr(msg, FORCE_TYPE))


def write_bag(path: str, storage: str) -> None:
    """One hour at 1 kHz of a TVP wire driven by a multi-level PRS, u = I^2."""
    t0 = time.perf_counter()
    current = prs_levels(SAMPLES, [0.0, 0.1, 0.2, 0.3, 0.35, 0.4], 1000, 5000, seed=1)
    wire = TvpModel(b1=5e-4, a1=(-0.9990, -5e-4),    # 1 kHz: time constants of seconds
                    units=ModelUnits(force_offset=2.9, force_scale=8.9, current_scale=0.4,
                                     input='current_squared'))
    force = wire.simulate(current) + np.random.default_rng(2).normal(0.0, 0.01, SAMPLES)
    write_series_bag(path, storage, force, current, RATE)
    print(f'wrote {path}: 3 x {SAMPLES} messages in {time.perf_counter() - t0:.1f} s')


def write_series_bag(path: str, storage: str, force: np.ndarray, current: np.ndarray,
                     rate: float) -> None:
    """Write force, current and current_command samples as excite logs them, fast."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    samples = len(force)
    period_ns = int(round(1e9 / rate))
    stamps = 1_700_000_000 * 10 ** 9 + (np.arange(samples, dtype=np.int64) * period_ns)
    # serialise by patching a template: the CDR layout of these messages is fixed
    tmpl = _wrench_template()
    n = len(tmpl)
    forces = np.frombuffer(tmpl * 1, np.uint8).reshape(1, n).repeat(samples, 0)
    view = forces.view(np.dtype({'names': ['sec', 'nsec', 'fz'],
                                 'formats': ['<i4', '<u4', '<f8'],
                                 'offsets': [4, 8, 4 + ((12 + 10 + 7) & ~7) + 16],
                                 'itemsize': n})).reshape(-1)
    view['sec'] = stamps // 10 ** 9
    view['nsec'] = stamps % 10 ** 9
    view['fz'] = force
    floats = np.zeros(samples, np.dtype({'names': ['h', 'v'], 'formats': ['<u4', '<f8'],
                                         'offsets': [0, 4], 'itemsize': 12}))
    floats['h'] = 0x100
    floats['v'] = current
    fbytes = floats.tobytes()
    wbytes = forces.tobytes()
    ts = typestore()
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        cf = w.add_connection('/force', FORCE_TYPE, typestore=ts)
        cc = w.add_connection('/current', FLOAT_TYPE, typestore=ts)
        cm = w.add_connection('/current_command', FLOAT_TYPE, typestore=ts)
        for k in range(samples):
            s = int(stamps[k])
            w.write(cf, s, wbytes[k * n:(k + 1) * n])
            w.write(cm, s + period_ns // 10, fbytes[k * 12:(k + 1) * 12])
            w.write(cc, s + period_ns // 5, fbytes[k * 12:(k + 1) * 12])


def bench_pipeline(bag: str) -> None:
    from sma_control.rosutil.node_process import executable_path
    out = tempfile.mkdtemp(prefix='sma_bench_identify_')
    cmd = [executable_path('identify'), '--ros-args', '-p', f'bag:={bag}',
           '-p', f'output:={out}/model.yaml', '-p', f'report:={out}/report']
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    stdout = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    code = os.waitstatus_to_exitcode(status)
    print(stdout)
    cpu = usage.ru_utime + usage.ru_stime
    print(f'identify on {bag}: exit {code}, {wall:.1f} s wall, '
          f'peak RSS {usage.ru_maxrss / 1024:.0f} MiB, CPU {cpu:.1f} s')
    print(f'outputs in {out}')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--bag', default=os.path.join(tempfile.gettempdir(),
                                                      'sma_bench_1h_1khz'))
    parser.add_argument('--storage', default='mcap', choices=('mcap', 'sqlite3'))
    parser.add_argument('--search-only', action='store_true')
    args = parser.parse_args()
    print(benchlib.machine() if hasattr(benchlib, 'machine') else '')
    bench_search()
    if args.search_only:
        return 0
    if not os.path.exists(args.bag):
        write_bag(args.bag, args.storage)
    bench_pipeline(args.bag)
    return 0


if __name__ == '__main__':
    sys.exit(main())
