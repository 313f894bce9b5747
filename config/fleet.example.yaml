# A fleet for `ros2 launch gpg_ros fleet.launch.py fleet:=this-file` (the agents) or real_fleet.launch.py (the
# agents, the pose aggregator and the goals publisher). Checked by gpg_ros.launch_plan.read_fleet.
policy: /opt/gpg/policies/single_integrator   # policy folder on every robot's computer
goals_file: /opt/gpg/mission.yaml             # optional: the goals publisher's first list (scenario or goal file)
parameters:                                   # shared by every robot_agent (see robot_agent.example.yaml)
  lockstep: false
  twist_stamped: true
  drive_model: unicycle
  lookahead: 0.12                             # m
  max_speed: 0.3                              # m/s, below the policy's 1.0
  hop_deadline: 0.03                          # s
  use_sim_time: false
robots:
  - id: 0
    remappings: {odom: /tb3_0/odom, cmd_vel: /tb3_0/cmd_vel}
    world_from_odom: [0.0, 0.0, 0.0]          # x m, y m, yaw rad of this robot's odom frame in the world
  - id: 1
    remappings: {odom: /tb3_1/odom, cmd_vel: /tb3_1/cmd_vel}
    world_from_odom: [1.0, 0.0, 0.0]
