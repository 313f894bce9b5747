"""One distribution, one ROS 2 (ament_python) package `gpg_ros`, four Python packages."""
import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "gpg_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    description="Graph policy gradients for large-scale unlabeled motion planning: offline training and a decentralized ROS 2 runtime",
    packages=find_packages(include=["gpg_core", "gpg_core.*", "gpg_ros", "gpg_ros.*", "gpg_sim_node", "gpg_sim_node.*", "gpg_msgs_py", "gpg_msgs_py.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        *[(f"share/{PACKAGE}/{folder}", glob(f"{folder}/*.json")) for folder in sorted(glob("scenarios/*"))],
        *[(f"share/{PACKAGE}/{folder}", [path for path in glob(f"{folder}/*")
                                          if os.path.isfile(path) and not path.endswith(".png")])
          for folder in sorted(glob("policies/*"))],  # what a robot needs to run a policy, and its card
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.rviz")),
    ],
    python_requires=">=3.10",
    # What a robot needs to run a policy: numpy maths only (no torch on robots); the assignment protocol's rounds
    # are compiled with numba (gpg_core.assignment.kernel).
    install_requires=["numpy>=1.26,<3", "scipy>=1.11,<2", "PyYAML>=6,<7", "numba==0.68.1"],
    extras_require={
        # Offline training, evaluation and plots.
        "train": ["torch==2.13.0", "matplotlib>=3.8,<4"],
        "test": ["pytest>=8,<10", "pytest-xdist>=3.5,<4", "hypothesis==6.151.0",
                 # colcon from PyPI: the tests build a workspace with this package
                 "colcon-core==0.21.3", "colcon-ros==0.5.0", "colcon-python-setup-py==0.2.9"],
        # Profiling the runtime (benchmarks/profile_runtime.py): a sampling profiler, no code changes.
        "profile": ["py-spy==0.4.3"],
        # ROS 2 Jazzy from PyPI wheels, for a plain virtual environment. On a machine with a
        # sourced /opt/ros/jazzy use the system rclpy instead and leave this extra out.
        "ros": [
            "ros-jazzy-rclpy[fastrtps]==7.1.6",
            "ros-jazzy-std-msgs==5.3.6",
            "ros-jazzy-geometry-msgs==5.3.6",
            "ros-jazzy-nav-msgs==5.3.6",
            "ros-jazzy-visualization-msgs==5.3.6",
            "ros-jazzy-rosgraph-msgs==2.0.3",
            "ros-jazzy-diagnostic-msgs==5.3.6",
            "rosbags==0.11.9",
            "mcap==1.6.0",
        ],
    },
    entry_points={
        "console_scripts": [
            "gpg-train = gpg_core.cli.train:main",
            "gpg-eval = gpg_core.cli.eval:main",
            "gpg-scenarios = gpg_core.cli.scenarios:main",
            "gpg-demo = gpg_core.cli.demo:main",
            "gpg-card = gpg_core.cli.card:main",
            "gpg-swarm = gpg_ros.swarm:main",
            "gpg-analyze = gpg_ros.analyze:main",
            "robot_agent = gpg_ros.robot_agent:main",
            "sim_node = gpg_sim_node.sim_node:main",
            "pose_aggregator = gpg_ros.pose_aggregator:main",
            "goals_publisher = gpg_ros.goals_publisher:main",
            "fleet_markers = gpg_ros.fleet_markers:main",
            "fleet_command = gpg_ros.fleet_command:main",
            "sros2_policy = gpg_ros.sros2_policy:main",
        ]
    },
    zip_safe=True,
    license="Apache-2.0",
    maintainer="gpg_ros maintainers",
    maintainer_email="maintainers@example.invalid",
)
