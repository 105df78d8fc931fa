"""
Identification against independent estimators, and bag decoding speed.

1. Accuracy and time of the project's SRIV (and its least-squares start,
   which is biased under output noise) against two output-error estimators
   from the package index, on the same output-error data:
   ``pysib.oe`` (prediction error, C optimiser) and ``sippy_unipi``
   ``system_identification(..., 'OE', OE_mod='OPT')`` (CasADi/IPOPT).
   Data: y = B/A u[k - delta] + white noise, a pseudo-random multi-level
   input as in the paper's experiment, Monte Carlo over seeds.  Cases: the
   paper's normalised linear model {1,1,1} (a1 = -0.9656, b = 0.0284) and a
   second-order {2,2,1}.  Index conventions: pysib ``oe(u, y, nb, nf, nz)``
   takes delta as ``nz``; sippy's B starts at z^-1, so its orders
   [nb, nf, theta] mean delta = theta + 1.
2. Decoding speed of the project's bag reader
   (``sma_control.ident.bag_io.read_bag``) against a plain rosbags loop
   (``Reader.messages`` + ``typestore.deserialize_cdr`` per message) on the
   same bags (force and current at 1 kHz, mcap and sqlite3).

These peers are installed only for this script (``pip install pysib
sippy-unipi``); a peer that cannot be imported or run is reported with the
reason, and the rest still runs.

    python bench/bench_identify_peers.py                    # 20 seeds; bags of 1e4, 1e5
    python bench/bench_identify_peers.py --seeds 5 --bag-sizes 10000
"""
import argparse
import contextlib
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Callable, Dict, List, Optional, Tuple

import benchlib  # noqa: I100 - sets the DDS domain first
import numpy as np
from scipy.signal import lfilter

from sma_control.ident.bag_io import FLOAT_TYPE, FORCE_TYPE, read_bag, typestore
from sma_control.ident.excitation import prs_levels
from sma_control.ident.sriv import least_squares, sriv, Structure

#: name, structure, A = [1, a1..an], B = [b0..], noise std
CASES = (
    ('paper linear {1,1,1}', Structure(1, 1, 1), (1.0, -0.9656), (0.0284,), 0.02),
    ('second order {2,2,1}', Structure(2, 2, 1), (1.0, -1.5, 0.7), (0.5, 0.3), 0.1),
)
SAMPLES = 4047          # the paper's experiment length

Estimator = Callable[[np.ndarray, np.ndarray, Structure], np.ndarray]


@contextlib.contextmanager
def quiet():
    """Silence stdout/stderr at the file-descriptor level (pysib's C code prints)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


def data(structure: Structure, a, b, noise: float, seed: int) -> Tuple[np.ndarray, np.ndarray]:
    """Output-error data: (u, y)."""
    u = prs_levels(SAMPLES, [0.0, 0.25, 0.5, 0.75, 1.0], 20, 100, seed=seed)
    num = np.concatenate([np.zeros(structure.delay), b])
    y = lfilter(num, a, u) + np.random.default_rng(1000 + seed).normal(0.0, noise, SAMPLES)
    return u, y


def truth(a, b) -> np.ndarray:
    """Parameters in the project's order [a1..an, b0..]."""
    return np.concatenate([a[1:], b])


# --- estimators, each returning [a1..an, b0..b(m-1)] ---------------------------------------
def est_sriv(u, y, s: Structure) -> np.ndarray:
    """Project SRIV."""
    return sriv(y, u, s).theta


def est_ls(u, y, s: Structure) -> np.ndarray:
    """Project least squares (SRIV's start; biased under output noise)."""
    return least_squares(y, u, s).theta


def est_pysib(u, y, s: Structure) -> np.ndarray:
    """pysib.oe: theta = [b1..bnb, f1..fnf], delay nz."""
    import pysib
    with quiet():
        theta, _ = pysib.oe(u, y, s.m, s.n, s.delay)
    return np.concatenate([theta[s.m:], theta[:s.m]])


def est_sippy(u, y, s: Structure) -> np.ndarray:
    """sippy_unipi OE (OPT): numerator/denominator in powers of z, B from z^-1."""
    from sippy_unipi import system_identification
    with quiet():
        model = system_identification(y, u, 'OE', OE_orders=[s.m, s.n, s.delay - 1],
                                      OE_mod='OPT')
    num = np.atleast_1d(np.asarray(model.NUMERATOR[0][0], float))
    den = np.atleast_1d(np.asarray(model.DENOMINATOR[0][0], float))
    den = den / den[0]
    b = num[-s.m:] if len(num) >= s.m else np.pad(num, (s.m - len(num), 0))
    # num / den in z with deg(den) = n: trailing entries of num are the z^-delay.. terms
    return np.concatenate([den[1:s.n + 1], b / 1.0])


ESTIMATORS: Dict[str, Estimator] = {
    'project SRIV': est_sriv,
    'project LS (biased start)': est_ls,
    'pysib oe': est_pysib,
    'sippy-unipi OE (OPT)': est_sippy,
}


def available(name: str) -> Optional[str]:
    """Return why estimator ``name`` cannot run, or None."""
    module = {'pysib oe': 'pysib', 'sippy-unipi OE (OPT)': 'sippy_unipi'}.get(name)
    if module is None:
        return None
    try:
        with quiet():
            __import__(module)
    except Exception as exc:  # noqa: B902 - any import failure is reported, not raised
        return f'import {module} failed: {type(exc).__name__}: {exc}'
    return None


def accuracy(seeds: int) -> None:
    """Monte Carlo over ``seeds`` for every case and estimator; print one table."""
    rows = []
    agreement = []
    for title, s, a, b, noise in CASES:
        true = truth(a, b)
        per: Dict[str, List[np.ndarray]] = {}
        times: Dict[str, List[float]] = {}
        failed: Dict[str, str] = {}
        for name in ESTIMATORS:
            reason = available(name)
            if reason:
                failed[name] = reason
        for seed in range(seeds):
            u, y = data(s, a, b, noise, seed)
            for name, fn in ESTIMATORS.items():
                if name in failed:
                    continue
                t = time.perf_counter()
                try:
                    theta = fn(u, y, s)
                except Exception as exc:  # noqa: B902 - a peer's failure is a result
                    failed[name] = f'{type(exc).__name__}: {exc}'
                    continue
                times.setdefault(name, []).append(time.perf_counter() - t)
                per.setdefault(name, []).append(np.asarray(theta, float))
        for name in ESTIMATORS:
            if name in failed and name not in per:
                rows.append([title, name, 'n/a', 'n/a', 'n/a', f'not run: {failed[name]}'])
                continue
            est = np.array(per[name])
            bias = np.abs(est.mean(axis=0) - true) / np.abs(true)
            spread = est.std(axis=0) / np.abs(true)
            rows.append([title, name, f'{100 * bias.max():.3f}', f'{100 * spread.max():.3f}',
                         f'{1e3 * float(np.median(times[name])):.2f}',
                         failed.get(name, '')])
        if 'project SRIV' in per:
            ref = np.array(per['project SRIV'])
            for name in ('pysib oe', 'sippy-unipi OE (OPT)'):
                if name in per and len(per[name]) == len(ref):
                    diff = np.max(np.abs(np.array(per[name]) - ref))
                    agreement.append([title, f'SRIV vs {name}', f'{diff:.2e}'])
    print(f'\naccuracy over {seeds} seeds, {SAMPLES} samples each '
          '(parameters relative to the truth, worst parameter)')
    print(benchlib.table(['case', 'estimator', 'bias %', 'spread (std) %',
                          'median time ms', 'note'], rows))
    if agreement:
        print('\nlargest parameter difference per seed, same data')
        print(benchlib.table(['case', 'pair', 'max |delta theta|'], agreement))


# --- bag decoding ------------------------------------------------------------------------
def write_bag(path: Path, storage: str, n: int) -> None:
    """Force (stamped) and current at 1 kHz, n messages each, with rosbags' Writer."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    ts = typestore()
    t = ts.types
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    rng = np.random.default_rng(0)
    force = 3.0 + rng.normal(0, 0.01, n)
    current = rng.uniform(0, 0.4, n)
    t0 = 1_700_000_000_000_000_000
    with Writer(path, version=9, storage_plugin=plugin) as w:
        cf = w.add_connection('/force', FORCE_TYPE, typestore=ts)
        cc = w.add_connection('/current', FLOAT_TYPE, typestore=ts)
        msg = t[FORCE_TYPE](
            header=t['std_msgs/msg/Header'](
                stamp=t['builtin_interfaces/msg/Time'](sec=0, nanosec=0), frame_id='sma_wire'),
            wrench=t['geometry_msgs/msg/Wrench'](
                force=t['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
                torque=t['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)))
        for k in range(n):
            stamp = t0 + k * 1_000_000
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            msg.wrench.force.z = float(force[k])
            w.write(cf, stamp, ts.serialize_cdr(msg, FORCE_TYPE))
            cmd = t[FLOAT_TYPE](data=float(current[k]))
            w.write(cc, stamp + 200_000, ts.serialize_cdr(cmd, FLOAT_TYPE))


def plain_rosbags(path: Path) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read the bag the straightforward way: deserialize every message with rosbags."""
    from rosbags.rosbag2 import Reader
    ts = typestore()
    stamps, force, current = [], [], []
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic in ('/force', '/current')]
        for conn, _, raw in reader.messages(connections=conns):
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            if conn.msgtype == FORCE_TYPE:
                stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
                force.append(msg.wrench.force.z)
            else:
                current.append(msg.data)
    return np.array(stamps), np.array(force), np.array(current)


def decoding(sizes: List[int], repeats: int) -> None:
    """Time both readers on the same bags, alternated; check they read the same numbers."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for storage in ('mcap', 'sqlite3'):
            for n in sizes:
                path = Path(tmp) / f'{storage}_{n}'
                write_bag(path, storage, n)
                project, plain = [], []
                for _ in range(repeats):
                    t = time.perf_counter()
                    series = read_bag(str(path))
                    project.append(time.perf_counter() - t)
                    t = time.perf_counter()
                    st, f, c = plain_rosbags(path)
                    plain.append(time.perf_counter() - t)
                same = (np.array_equal(series.force.value, f)
                        and np.array_equal(series.current.value, c)
                        and np.array_equal(series.force.stamp_ns, st))
                msgs = 2 * n
                tp, tq = min(project), min(plain)
                rows.append([storage, msgs, f'{msgs / tp:.0f}', f'{msgs / tq:.0f}',
                             f'{tq / tp:.1f}', 'yes' if same else 'NO'])
                print(f'  {storage} {msgs} messages done', flush=True)
    print(f'\nbag decoding, force + current messages, best of {repeats}')
    print(benchlib.table(['storage', 'messages', 'project msg/s', 'plain rosbags msg/s',
                          'speed-up', 'same values'], rows))


def main(argv: Optional[List[str]] = None) -> int:
    """Run both parts and print their tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', type=int, default=20)
    parser.add_argument('--bag-sizes', type=int, nargs='+', default=[10_000, 100_000],
                        help='messages per topic')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--skip-bags', action='store_true')
    args = parser.parse_args(argv)
    benchlib.print_machine()
    accuracy(args.seeds)
    if not args.skip_bags:
        decoding(args.bag_sizes, args.repeats)
    return 0


if __name__ == '__main__':
    sys.exit(main())
