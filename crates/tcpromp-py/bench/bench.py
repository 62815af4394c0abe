#!/usr/bin/env python3
"""Benchmarks of the Python bindings (issue 15, item 4). Prints one line per measurement.

1. fk call overhead: `tcpromp.fk(q)` per call from Python (the whole call: argument check,
   forward kinematics, a new 4 x 4 array), beside a trivial method call on the same object
   (`Robot.n_dofs`, the binding's floor) and `tcpromp.fk` on a list (conversion included).
2. ProMP fit from numpy, 100 x 30 x 7 seeded data (K = 35), against movement_primitives'
   `ProMP.imitate` on the same data (EM; `--mp-iter` iterations, default 1, timed per iteration).
3. adapt from Python against the CLI on the same scene and seed: wall time of `tcpromp.adapt`
   in-process vs the `tcpromp adapt` process, medians of `--repeats` runs.

Usage: python bench/bench.py [--cli target/release/tcpromp] [--scene scenes/single_obstacle.toml]
       [--repeats 3] [--mp-iter 1] [--skip-mp] [--skip-adapt]
"""
import argparse
import json
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import timeit

import numpy as np

import tcpromp

ROOT = pathlib.Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "crates" / "tcpromp-py" / "tests"))
from helpers import demonstrations  # noqa: E402  (the test suite's seeded generator)


def per_call_us(fn, number):
    best = min(timeit.repeat(fn, number=number, repeat=5))
    return 1e6 * best / number


def bench_fk():
    q = np.array([0.1, 0.2, -0.1, 1.0, 0.05, 1.0, 0.3])
    robot = tcpromp.Robot.xarm7()
    n = 100_000
    fk = per_call_us(lambda: tcpromp.fk(q), n)
    method = per_call_us(lambda: robot.fk(q), n)
    floor = per_call_us(lambda: robot.n_dofs, n)
    as_list = per_call_us(lambda: tcpromp.fk([0.1, 0.2, -0.1, 1.0, 0.05, 1.0, 0.3]), n // 10)
    print(f"fk: tcpromp.fk(q) {fk:.2f} us/call, Robot.fk(q) {method:.2f} us/call "
          f"(whole call incl. FK and a new 4x4 array; target <= 5 us); trivial getter "
          f"Robot.n_dofs {floor:.2f} us; fk(list) {as_list:.2f} us (best of 5 x {n} calls)")
    return fk


def bench_fit(mp_iter, skip_mp):
    s, demos = demonstrations(100, seed=1)
    tcpromp.ProMP.from_trajectories(demos)  # warm-up
    times = []
    for _ in range(20):
        t0 = time.perf_counter()
        tcpromp.ProMP.from_trajectories(demos, n_basis=35)
        times.append(time.perf_counter() - t0)
    ours = statistics.median(times)
    print(f"fit: tcpromp.ProMP.from_trajectories(100 x 30 x 7 array, K=35) median {1e3 * ours:.2f} ms "
          f"(min {1e3 * min(times):.2f}, 20 runs)")
    if skip_mp:
        return
    try:
        from movement_primitives.promp import ProMP
    except ImportError:
        print("fit: movement_primitives not installed (pip install movement_primitives): skipped")
        return
    peer = ProMP(n_dims=7, n_weights_per_dim=35)
    t0 = time.perf_counter()
    peer.imitate([s.copy() for _ in demos], list(demos), n_iter=mp_iter)
    theirs = (time.perf_counter() - t0) / mp_iter
    print(f"fit: movement_primitives ProMP.imitate same data, {theirs:.3f} s per EM iteration "
          f"({mp_iter} iteration(s); its default n_iter is 1000) -> tcpromp is "
          f"{theirs / ours:.0f}x faster than ONE EM iteration (target >= 1000x)")


def bench_adapt(cli, scene, repeats, seed=0):
    sc = tcpromp.Scene.load(str(scene))
    tcpromp.adapt(sc, seed=seed)  # warm-up (page cache, thread pool)
    py, cli_wall, py_int, cli_int = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            t0 = time.perf_counter()
            _, result = tcpromp.adapt(sc, seed=seed)
            py.append(time.perf_counter() - t0)
            py_int.append(result["timing"]["offline_s"] + result["timing"]["online_s"]
                          + result["timing"]["check_s"])
            out = os.path.join(tmp, f"run{i}")
            t0 = time.perf_counter()
            subprocess.run([str(cli), "adapt", "--scene", str(scene), "--out", out, "--seed",
                            str(seed)], check=True, capture_output=True)
            cli_wall.append(time.perf_counter() - t0)
            with open(os.path.join(out, "result.json")) as f:
                t = json.load(f)["timing"]
            cli_int.append(t["offline_s"] + t["online_s"] + t["check_s"])
    mp, mc = statistics.median(py), statistics.median(cli_wall)
    ip, ic = statistics.median(py_int), statistics.median(cli_int)
    print(f"adapt ({scene.name}, seed {seed}, offline + online, {repeats} runs each, interleaved): "
          f"Python wall {mp:.3f} s vs CLI process wall {mc:.3f} s ({100 * (mp / mc - 1):+.1f} %); "
          f"library-reported offline+online+check {ip:.3f} s (Python) vs {ic:.3f} s (CLI) "
          f"({100 * (ip / ic - 1):+.1f} %); target within 10 %")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cli", default=str(ROOT / "target" / "release" / "tcpromp"))
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "single_obstacle.toml"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--mp-iter", type=int, default=1)
    ap.add_argument("--skip-mp", action="store_true")
    ap.add_argument("--skip-adapt", action="store_true")
    args = ap.parse_args()
    print(f"tcpromp {tcpromp.__version__}, Python {platform.python_version()}, numpy "
          f"{np.__version__}, {platform.machine()}, {os.cpu_count()} CPUs, load average "
          f"{', '.join(f'{v:.1f}' for v in os.getloadavg())}")
    bench_fk()
    bench_fit(args.mp_iter, args.skip_mp)
    if not args.skip_adapt:
        bench_adapt(pathlib.Path(args.cli), pathlib.Path(args.scene), args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
