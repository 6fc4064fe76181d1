"""plannetx_ros: the PlanNetX longitudinal planner (Hoffmann et al., L4DC 2024) as a ROS 2 package.

The mathematics lives in :mod:`plannetx_ros.core` (ROS-free); nodes, bag tools and message adapters
depend on it, never the reverse.
"""

import os as _os

# The planners are single-threaded; OpenBLAS worker threads that spin after every small numpy
# call steal the second core of small machines (measured here). Respect an explicit setting.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"
