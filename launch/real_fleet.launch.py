"""A real fleet's first run: one robot_agent per robot and the bridge (pose aggregator, goals publisher).

    ros2 launch gpg_ros real_fleet.launch.py fleet:=/path/to/fleet.yaml

The pose aggregator builds /swarm/poses from each robot's odometry (its remapped
odom topic and world_from_odom in the fleet file); the goals publisher puts the
fleet file's goals_file on /goals and takes new lists on /swarm/goals_request.
Run it on one computer of the fleet's network; the agents may run on the robots
instead (fleet.launch.py there). Decided by gpg_ros.launch_plan.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration

from gpg_ros.launch_plan import agent_nodes, bridge_nodes, launch_nodes, read_fleet


def nodes(context):
    fleet = read_fleet(LaunchConfiguration("fleet").perform(context))
    return launch_nodes(agent_nodes(fleet) + bridge_nodes(fleet))


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("fleet", description="fleet file (YAML)"),
        OpaqueFunction(function=nodes),
    ])
