"""plannetx_ros: the PlanNetX longitudinal planner (Hoffmann et al., L4DC 2024) as a ROS 2 package.

The mathematics lives in :mod:`plannetx_ros.core` (ROS-free); nodes, bag tools and message adapters
depend on it, never the reverse. Importing it changes nothing in the process; the entry points
limit the BLAS threads (``core.threads``).
"""

__version__ = "0.1.0"
