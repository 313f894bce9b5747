"""The simulator and one robot_agent per robot in real time, on a sourced ROS 2 Jazzy install.

    ros2 launch gpg_ros simulation.launch.py scenario:=/path/to/scenario.json policy:=/path/to/policy [rate:=1.0]

What gpg-swarm starts, without its bag recorder and network laboratory (record
with `ros2 bag record /swarm/poses ...` and read it back with
`gpg-analyze BAG --scenario FILE`). Decided by gpg_ros.launch_plan.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration

from gpg_core.scenario import load_scenario
from gpg_ros.launch_plan import launch_nodes, simulation_nodes


def nodes(context):
    scenario = LaunchConfiguration("scenario").perform(context)
    policy = LaunchConfiguration("policy").perform(context)
    rate = float(LaunchConfiguration("rate").perform(context))
    return launch_nodes(simulation_nodes(scenario, policy, load_scenario(scenario).num_robots, rate))


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("scenario", description="scenario file (JSON or YAML)"),
        DeclareLaunchArgument("policy", description="policy folder"),
        DeclareLaunchArgument("rate", default_value="1.0", description="simulated s per wall s"),
        OpaqueFunction(function=nodes),
    ])
