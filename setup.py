"""ament_python package plannetx_ros (works with `pip install .`, `pip install -e .` and `colcon build`).

The C libraries (the MPC's solver, the learned planners' roll-out) are compiled here by
plannetx_ros/core/native.py's build_all (a portable baseline and optimised variants; the one build
definition, also used at run time when no current build is found): into build_lib for an install,
next to the sources for an editable install.
"""
import importlib.util
import logging
import os
import sys
from glob import glob
from pathlib import Path

from setuptools import Distribution, find_packages, setup
from setuptools.command.build_ext import build_ext

package_name = "plannetx_ros"
_HERE = Path(__file__).resolve().parent


def _native_module():
    """plannetx_ros/core/native.py loaded by path (standard library only: nothing is installed yet)."""
    spec = importlib.util.spec_from_file_location("_plannetx_native_build", _HERE / "plannetx_ros/core/native.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod   # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


class BuildNative(build_ext):
    """build_ext that also builds the C libraries (ctypes-loaded shared objects, not Python extensions)."""

    def run(self):
        super().run()
        native = _native_module()
        logging.basicConfig(level=logging.INFO, format="%(message)s")
        in_place = self.inplace or getattr(self, "editable_mode", False)
        out = None if in_place else Path(self.build_lib) / package_name / "core"
        try:
            self._native_outputs = [str(p) for p in native.build_all(out)]
        except native.NativeBuildError as exc:
            if os.environ.get("PLANNETX_REQUIRE_NATIVE"):
                raise
            # no compiler: the package still works (CasADi MPC, numpy roll-out), slower
            logging.warning("plannetx_ros: C libraries not built (%s)", exc)
            self._native_outputs = []

    def get_outputs(self):
        return super().get_outputs() + list(getattr(self, "_native_outputs", []))


class BinaryDistribution(Distribution):
    """The package ships compiled libraries: a platform wheel, and build_ext always runs."""

    def has_ext_modules(self):
        return True

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=["plannetx_ros", "plannetx_ros.*", "msg_adapters", "msg_adapters.*"]),
    # the C sources stay in the package: the build key checks an installed library against them
    package_data={"plannetx_ros.core.planners": ["_ipm.c", "_ipm.h"], "plannetx_ros.core.learning": ["rollout.c"],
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
    cmdclass={"build_ext": BuildNative},
    distclass=BinaryDistribution,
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
