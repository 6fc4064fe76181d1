"""The planner runtime's thread policy: after a build, torch (when loaded) plans single-threaded."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

# torch loaded with two threads (its default is one per core), then a pool build; prints torch's threads
CODE = """
import torch
torch.set_num_threads(2)
from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.runtime.planner import BackendPool
BackendPool(OcpConfig(), "brake", background=False, torch_threads={threads})
print(torch.get_num_threads())
"""


@pytest.mark.parametrize("threads,env,expect", [(1, {}, "1"), (None, {}, "2"), (1, {"OMP_NUM_THREADS": "2"}, "2")])
def test_backend_pool_limits_torch_threads_unless_told_otherwise(threads, env, expect):
    pytest.importorskip("torch")
    base = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                              "MKL_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", CODE.format(threads=threads)], capture_output=True, text=True,
                         timeout=300, env={**base, **env})
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == expect


def test_limit_torch_threads_never_imports_torch():
    code = ("import sys\nfrom plannetx_ros.core.threads import limit_torch_threads\n"
            "print(limit_torch_threads(1), 'torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.split() == ["False", "False"], out.stderr[-2000:]
