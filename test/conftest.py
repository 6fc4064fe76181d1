"""Shared pytest fixtures. ROS fixtures follow ROS2_ON_PYPI.md section 7 (private Context per test)."""
from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


# ------------------------------------------------------------------------------------------------
# ROS fixtures (test_nodes*, test_bag*): ROS2_ON_PYPI.md section 7 -- a private Context and a distinct
# ROS domain id per test. Concurrent pytest runs on one machine must not share ids: each run takes one
# block of 10 ids (20 + slot * 10, slot 0..7; valid ids are 0..101), starting at the slot derived from
# its pid and holding an flock on a per-slot file for the whole session, or TEST_DOMAIN_BASE if set.
# ROS is imported lazily so tests that need no ROS pay nothing.
import fcntl  # noqa: E402
import itertools  # noqa: E402
import tempfile  # noqa: E402

_DOMAIN_LOCKS: list = []


def _domain_base() -> int:
    env = os.environ.get("TEST_DOMAIN_BASE")
    if env:
        return int(env)
    start = os.getpid() % 8
    for i in range(8):
        slot = (start + i) % 8
        fh = open(os.path.join(tempfile.gettempdir(), f"plannetx_test_domains_{slot}.lock"), "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        _DOMAIN_LOCKS.append(fh)
        return 20 + slot * 10
    return 20 + start * 10


_DOMAIN_IDS = None


@pytest.fixture
def domain_id() -> int:
    """A ROS domain id of this run's block (cycled: a test's processes are gone when the id comes back)."""
    global _DOMAIN_IDS
    if _DOMAIN_IDS is None:
        base = _domain_base()
        _DOMAIN_IDS = itertools.cycle(range(base, base + 10))
    return next(_DOMAIN_IDS)


@pytest.fixture
def ros_ctx(domain_id):
    """A private, initialised rclpy Context on ``domain_id`` (shut down after the test)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def ros_env(domain_id, tmp_path) -> dict:
    """Environment for node subprocesses: inherited, own ROS_DOMAIN_ID, localhost discovery, own log dir."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_LOG_DIR=str(tmp_path / "ros_log"), PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env
