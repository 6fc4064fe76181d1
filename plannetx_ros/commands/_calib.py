"""A machine-speed reference printed with every benchmark (this machine's speed varies by 2x or more
between days and even within an hour: it is a shared virtual machine). Two fixed workloads, each the
minimum of 5 runs: a pure-Python loop (interpreter speed) and a float32 256x256 matrix-vector
product from numpy (vector units and cache). Compare benchmark figures only together with these.
"""
from __future__ import annotations

import time

import numpy as np


def machine_speed() -> dict[str, float]:
    """{'python_loop_ms': 1e6 integer additions in CPython, 'matvec_us': one 256x256 float32 product}."""
    best_loop = best_mv = float("inf")
    w = np.random.default_rng(0).standard_normal((256, 256)).astype(np.float32)
    h = np.ones(256, np.float32)
    for _ in range(5):
        t0 = time.perf_counter()
        acc = 0
        for i in range(1_000_000):
            acc += i
        best_loop = min(best_loop, time.perf_counter() - t0)
        t0 = time.perf_counter()
        for _ in range(200):
            w @ h
        best_mv = min(best_mv, (time.perf_counter() - t0) / 200)
    return {"python_loop_ms": 1e3 * best_loop, "matvec_us": 1e6 * best_mv}


def describe(speed: dict[str, float]) -> str:
    return (f"machine speed reference: python loop {speed['python_loop_ms']:.0f} ms, "
            f"256x256 float32 matvec {speed['matvec_us']:.1f} us (smaller is faster)")
