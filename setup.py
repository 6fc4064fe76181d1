"""ament_python package plannetx_ros (works with `pip install .` and `colcon build`)."""
from glob import glob

from setuptools import find_packages, setup

package_name = "plannetx_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=["plannetx_ros", "plannetx_ros.*", "msg_adapters", "msg_adapters.*"]),
    package_data={"plannetx_ros.core.planners": ["_ipm.c"], "plannetx_ros.core.learning": ["rollout.c"],
                  "plannetx_ros": ["models/*.pt", "models/*.json", "models/*.onnx"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/params", glob("params/*.yaml")),   # node and OCP parameters only
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    # rosbags: the planner node's provenance and every bag reader
    install_requires=["setuptools", "numpy", "pyyaml", "casadi", "rosbags>=0.11"],
    zip_safe=False,
    maintainer="plannetx_ros developers",
    maintainer_email="dev@plannetx.invalid",
    description="PlanNetX longitudinal planning (MPC + learned) for ROS 2 Jazzy",
    license="Apache-2.0",
    tests_require=["pytest"],
    extras_require={"ray": ["ray==2.48.0"]},  # `benchmark --ray` (2.48.0: the newest Ray that accepts protobuf 3.20.2)
    entry_points={
        "console_scripts": [
            "plannetx-ros = plannetx_ros.cli:main",
            "scenario_player = plannetx_ros.nodes.scenario_player:main",
            "planner = plannetx_ros.nodes.planner:main",
            "mcap_logger = plannetx_ros.nodes.mcap_logger:main",
            "bag_player = plannetx_ros.nodes.bag_player:main",
        ],
    },
)
