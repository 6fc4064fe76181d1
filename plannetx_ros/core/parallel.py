"""Ray, the optional extra for work beyond one machine: one way to start and stop a session."""
from __future__ import annotations

import contextlib
from typing import Any, Iterator

RAY_HINT = "Ray is an optional extra: pip install 'plannetx_ros[ray]' (or pip install ray==2.48.0)"


@contextlib.contextmanager
def ray_session(address: str, workers: int) -> Iterator[Any]:
    """The ``ray`` module with a session: a local instance with ``workers`` CPUs (``address`` 'local')
    or the cluster at ``address``; one that is already initialised is used and left running, one
    started here is shut down on exit. ``ValueError`` with how to get Ray when it is not installed."""
    try:
        import ray
    except ImportError:
        raise ValueError(f"--ray: {RAY_HINT}") from None
    started = False
    if not ray.is_initialized():
        if address == "local":
            ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
        started = True
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()
