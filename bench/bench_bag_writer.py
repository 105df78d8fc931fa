"""
excite's bag writer: its cost per message against rosbags' Writer, and what a kill would lose.

    python bench/bench_bag_writer.py [--samples 100000] [--paced-seconds 5] [--rates 1000 100]

1. Cost: ``--samples`` force samples, each with its current and command
   (three messages, as excite files them), written as fast as possible to
   a new bag by ``ExperimentBag`` (``rosbag_writer.BagWriter``: a chunk every
   300 messages, fsync every second) and by rosbags' ``Writer`` as excite
   used it before (1 MiB chunks, everything else at close), both storages;
   best of 3 runs, microseconds a message.
2. The bound: ``--paced-seconds`` of samples at each of ``--rates`` Hz paced by the
   wall clock, with ``tick`` every 50 ms as excite calls it; the most
   messages and the longest wall time a message waited before its chunk was
   on disk (the most a SIGKILL could have lost), and for rosbags' Writer
   (the same force messages, unpaced) the bytes on disk before close.

3. Reading: ``read_bag`` (what identify does first) of ``--read-samples``
   samples written by each writer, mcap: best of 3, and the same bag cut in
   the middle of its last chunk (read through ``bag_recovery``).

Pure files, no ROS: what excite adds around the writer is its callbacks.
"""
import argparse
import os
import shutil
import tempfile
import time

import benchlib
from rosbags.rosbag2 import StoragePlugin, Writer
from sma_control.ident.bag_io import encode_float64, FLOAT_TYPE, FORCE_TYPE, typestore
from sma_control.ident.bag_writer import ExperimentBag

T0 = 1_700_000_000_000_000_000


def force_raw(k: int, period_ns: int) -> bytes:
    ts = typestore()
    m = ts.types[FORCE_TYPE]
    t = T0 + k * period_ns
    header = ts.types['std_msgs/msg/Header'](
        stamp=ts.types['builtin_interfaces/msg/Time'](sec=t // 10**9, nanosec=t % 10**9),
        frame_id='load_cell')
    vec = ts.types['geometry_msgs/msg/Vector3']
    wrench = ts.types['geometry_msgs/msg/Wrench'](force=vec(x=0.0, y=0.0, z=0.01 * k),
                                                  torque=vec(x=0.0, y=0.0, z=0.0))
    return bytes(ts.serialize_cdr(m(header=header, wrench=wrench), FORCE_TYPE))


def write_new(path: str, storage: str, raws, currents) -> float:
    start = time.perf_counter()
    bag = ExperimentBag(path, storage, '/force', '/current', '/current_command', stamps=True)
    for raw, cur in zip(raws, currents):
        bag.write_force(raw, 0)
        bag.write_current(cur, 0)
        bag.write_command(0.1, 0)
    bag.close()
    return time.perf_counter() - start


def write_old(path: str, storage: str, raws, currents) -> float:
    """Write with rosbags' Writer as ExperimentBag used it before (same log times)."""
    start = time.perf_counter()
    ts = typestore()
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    w = Writer(path, version=9, storage_plugin=plugin)
    w.open()
    cf = w.add_connection('/force', FORCE_TYPE, typestore=ts)
    cc = w.add_connection('/current', FLOAT_TYPE, typestore=ts)
    cm = w.add_connection('/current_command', FLOAT_TYPE, typestore=ts)
    for k, (raw, cur) in enumerate(zip(raws, currents)):
        t = T0 + k * 1_000_000
        w.write(cf, t, raw)
        w.write(cc, t + 1000, cur)
        w.write(cm, t + 2000, encode_float64(0.1))
    w.close()
    return time.perf_counter() - start


def cost(samples: int) -> None:
    raws = [force_raw(k, 1_000_000) for k in range(samples)]
    currents = [encode_float64(0.001 * k) for k in range(samples)]
    rows = []
    for storage in ('mcap', 'sqlite3'):
        times = {}
        for name, fn in (('BagWriter (ExperimentBag)', write_new),
                         ("rosbags' Writer", write_old)):
            best = float('inf')
            for _ in range(3):
                tmp = tempfile.mkdtemp(prefix='sma_bench_bag_')
                try:
                    best = min(best, fn(os.path.join(tmp, 'b'), storage, raws, currents))
                finally:
                    shutil.rmtree(tmp)
            times[name] = best
            rows.append([storage, name, f'{best / (3 * samples) * 1e6:.2f}',
                         f'{3 * samples / best:,.0f}'])
        new, old = times.values()
        rows[-2].append(f'{new / old:.2f}')
        rows[-1].append('1')
    print(f'\n### Cost: {samples} samples x 3 messages, best of 3\n')
    print(benchlib.table(['storage', 'writer', 'us / message', 'messages / s',
                          'time vs rosbags'], rows))


def bound(seconds: float, rate: float, rows) -> None:
    period = 1.0 / rate
    n = int(seconds * rate)
    raws = [force_raw(k, int(period * 1e9)) for k in range(n)]
    for storage in ('mcap', 'sqlite3'):
        tmp = tempfile.mkdtemp(prefix='sma_bench_bag_')
        try:
            bag = ExperimentBag(os.path.join(tmp, 'b'), storage, '/force', '/current',
                                '/current_command', stamps=True)
            start = time.monotonic()
            next_tick = start
            for k in range(n):
                while time.monotonic() < start + k * period:
                    pass
                bag.write_force(raws[k], 0)
                bag.write_current(encode_float64(0.1), 0)
                bag.write_command(0.1, 0)
                if time.monotonic() >= next_tick:
                    bag.tick()
                    next_tick += 0.05
            w = bag.writer
            rows.append([f'{rate:g}', storage, 'BagWriter', n * 3, w.chunks,
                         w.max_pending_messages,
                         f'{w.max_pending_s * 1e3:.0f}'])
            bag.close()
            old = os.path.join(tmp, 'old')
            wr = Writer(old, version=9, storage_plugin=StoragePlugin.MCAP
                        if storage == 'mcap' else StoragePlugin.SQLITE3)
            wr.open()
            ts = typestore()
            cf = wr.add_connection('/force', FORCE_TYPE, typestore=ts)
            for k in range(n):
                wr.write(cf, T0 + k, raws[k])
            f = os.path.join(old, 'old.mcap' if storage == 'mcap' else 'old.db3')
            on_disk = os.path.getsize(f)
            wr.close()
            rows.append([f'{rate:g}', storage, "rosbags' Writer (force only)", n, '-',
                         f'{on_disk} bytes on disk before close', '-'])
        finally:
            shutil.rmtree(tmp)


def bounds(seconds: float, rates) -> None:
    rows = []
    for rate in rates:
        bound(seconds, rate, rows)
    print(f'\n### The bound: {seconds:g} s paced by the wall clock, tick every 50 ms\n')
    print(benchlib.table(['rate [Hz]', 'storage', 'writer', 'messages', 'chunks',
                          'most messages waiting', 'longest wait [ms]'], rows))


def reading(samples: int) -> None:
    from sma_control.ident.bag_io import read_bag
    raws = [force_raw(k, 1_000_000) for k in range(samples)]
    currents = [encode_float64(0.001 * k) for k in range(samples)]
    tmp = tempfile.mkdtemp(prefix='sma_bench_bag_')
    rows = []
    try:
        new, old = os.path.join(tmp, 'new'), os.path.join(tmp, 'old')
        write_new(new, 'mcap', raws, currents)
        write_old(old, 'mcap', raws, currents)
        cut = os.path.join(tmp, 'cut')
        os.mkdir(cut)
        with open(os.path.join(new, 'new.mcap'), 'rb') as f:
            data = f.read()
        with open(os.path.join(cut, 'cut.mcap'), 'wb') as f:
            f.write(data[:len(data) - 2000])
        for name, path in (('BagWriter (ExperimentBag)', new), ("rosbags' Writer", old),
                           ('BagWriter, killed (no footer, no metadata.yaml)', cut)):
            best = float('inf')
            for _ in range(3):
                t = time.perf_counter()
                series = read_bag(path)
                best = min(best, time.perf_counter() - t)
            rows.append([name, len(series.force.value), f'{best:.2f}',
                         f'{best / (2 * samples) * 1e6:.2f}'])
    finally:
        shutil.rmtree(tmp)
    print(f'\n### Reading: read_bag of {samples} samples (force + current), mcap, best of 3\n')
    print(benchlib.table(['written by', 'samples read', 'seconds', 'us / message'], rows))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--samples', type=int, default=100_000)
    ap.add_argument('--paced-seconds', type=float, default=5.0)
    ap.add_argument('--rates', type=float, nargs='+', default=[1000.0, 100.0])
    ap.add_argument('--read-samples', type=int, default=300_000)
    a = ap.parse_args()
    benchlib.print_machine()
    cost(a.samples)
    bounds(a.paced_seconds, a.rates)
    reading(a.read_samples)


if __name__ == '__main__':
    main()
