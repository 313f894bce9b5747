"""Start one robot_agent per robot of a fleet file on a sourced ROS 2 Jazzy install.

    ros2 launch gpg_ros fleet.launch.py fleet:=/path/to/fleet.yaml

The fleet file (see share/gpg_ros/config/fleet.example.yaml) lists the
policy folder, shared parameters and, per robot, its id and any parameter of
its own (remappings of odom and cmd_vel, world_from_odom, drive_model, ...).
Every agent runs in namespace robot_<id>. This file needs launch and
launch_ros, which exist only on a real ROS install (not as PyPI wheels), so
gpg-swarm, not this file, is what the tests run.
"""
import yaml
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def agents(context):
    with open(LaunchConfiguration("fleet").perform(context)) as handle:
        fleet = yaml.safe_load(handle)
    shared = dict(fleet.get("parameters", {}), policy=fleet["policy"])
    nodes = []
    for robot in fleet["robots"]:
        robot = dict(robot)
        robot_id = int(robot.pop("id"))
        remappings = [tuple(pair) for pair in robot.pop("remappings", {}).items()]
        nodes.append(Node(package="gpg_ros", executable="robot_agent", namespace=f"robot_{robot_id}",
                          name="robot_agent", parameters=[dict(shared, robot_id=robot_id, **robot)],
                          remappings=remappings, output="screen"))
    return nodes


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("fleet", description="fleet file (YAML)"),
        OpaqueFunction(function=agents),
    ])
