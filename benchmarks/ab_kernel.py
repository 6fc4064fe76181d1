"""A/B of the PlanNetX C kernel: the kernel (``rollout.c``) of a git revision vs the working tree, side by
side in one process (alternating rounds), on the shipped ``plannetx`` weights.

Usage: .venv/bin/python benchmarks/ab_kernel.py REV [INSTANCES]
Prints, per round and kernel, the median and 95 % quantile over instances of the minimum of 20
plans (and first controls), and the largest control difference between the two kernels.
"""
from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from plannetx_ros.commands._calib import describe, machine_speed  # noqa: E402
from plannetx_ros.core.config import OcpConfig  # noqa: E402
from plannetx_ros.core.learning import fast  # noqa: E402
from plannetx_ros.core.learning.checkpoint import load_checkpoint  # noqa: E402
from plannetx_ros.core.planners.learned import LearnedPlanner, shipped_checkpoint  # noqa: E402
from plannetx_ros.core.sampling import sample_problem  # noqa: E402


def _kernel_at(rev: str) -> str:
    """The kernel source of revision ``rev``: ``rollout.c``, or the ``_C_SOURCE`` string of the older
    ``compress.py`` that held it."""
    show = lambda path: subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{path}"],  # noqa: E731
                                       capture_output=True, text=True)
    c = show("plannetx_ros/core/learning/rollout.c")
    if c.returncode == 0:
        return c.stdout
    old_py = show("plannetx_ros/core/learning/compress.py")
    if old_py.returncode != 0:
        raise SystemExit(f"no roll-out kernel in revision {rev}")
    return re.search(r'_C_SOURCE = r"""(.*?)"""', old_py.stdout, re.S).group(1)


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__)
        return 2
    rev, n = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 300
    old_src = _kernel_at(rev)
    cfg = OcpConfig()
    model, _ = load_checkpoint(shipped_checkpoint("plannetx"), cfg)
    fasts = {}
    for name, src in ((rev, old_src), ("working tree", fast.kernel_source())):
        fast._C_LIB = fast._native(source=src) or False   # the kernel the next fast_model uses
        fasts[name] = fast.fast_model(model, np.float32, native=True)
        if not fasts[name].native:
            raise SystemExit("no C compiler: nothing to compare")
    rng = np.random.default_rng(0)
    lp = LearnedPlanner(cfg, "plannetx")
    inputs = [lp._inputs(sample_problem(rng, cfg)[0]) for _ in range(n)]
    print(describe(machine_speed()))
    for rnd in range(2):
        for name, f in fasts.items():
            tp, tu = [], []
            for x0, P in inputs:
                bp = bu = np.inf
                for _ in range(20):
                    t0 = time.perf_counter()
                    f.plan(x0, P)
                    t1 = time.perf_counter()
                    f.first_control(x0, P)
                    t2 = time.perf_counter()
                    bp, bu = min(bp, t1 - t0), min(bu, t2 - t1)
                tp.append(bp)
                tu.append(bu)
            tp, tu = np.array(tp) * 1e3, np.array(tu) * 1e3
            print(f"round {rnd + 1} {name:>14s}: plan median {np.median(tp):.3f} p95 {np.quantile(tp, .95):.3f} ms; "
                  f"first control median {np.median(tu):.4f} p95 {np.quantile(tu, .95):.4f} ms")
    a, b = fasts.values()
    du = max(float(np.max(np.abs(a.plan(x0, P)[1] - b.plan(x0, P)[1]))) for x0, P in inputs[:50])
    print(f"max |dU| between the kernels (50 instances): {du:.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
