"""Start one robot_agent per robot of a fleet file on a sourced ROS 2 Jazzy install.

    ros2 launch gpg_ros fleet.launch.py fleet:=/path/to/fleet.yaml

The fleet file (see share/gpg_ros/config/fleet.example.yaml) lists the
policy folder, shared parameters and, per robot, its id and any parameter of
its own (remappings of odom and cmd_vel, world_from_odom, drive_model, ...).
Every agent runs in namespace robot_<id>. What is started is decided by
gpg_ros.launch_plan (tested without launch, which exists only on a ROS install);
real_fleet.launch.py adds the pose aggregator and the goals publisher.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration

from gpg_ros.launch_plan import agent_nodes, launch_nodes, read_fleet


def nodes(context):
    return launch_nodes(agent_nodes(read_fleet(LaunchConfiguration("fleet").perform(context))))


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("fleet", description="fleet file (YAML)"),
        OpaqueFunction(function=nodes),
    ])
