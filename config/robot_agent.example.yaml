# Parameters of one real robot's agent:
#   ros2 run gpg_ros robot_agent --ros-args -r __ns:=/robot_3 --params-file robot_agent.example.yaml \
#        -r odom:=/base/odom -r cmd_vel:=/base/cmd_vel
/**:
  ros__parameters:
    robot_id: -1                 # -1: from the namespace robot_<i>
    policy: /opt/gpg/policies/single_integrator
    lockstep: false              # real robots run in real time
    control_rate: 10.0           # Hz; the policy was trained at dt 0.1 s
    twist_stamped: true          # geometry_msgs/TwistStamped on cmd_vel
    drive_model: unicycle        # differential drive: v, omega of a look-ahead point
    lookahead: 0.12              # m ahead of the axle
    max_speed: 0.3               # m/s
    max_angular_speed: 1.5       # rad/s
    world_from_odom: [2.0, -1.0, 1.5708]   # pose of this robot's odom frame in the world (x m, y m, yaw rad)
    sense_radius: 0.0            # 0: the policy's (3 m)
    comm_radius: 0.0             # 0: the policy's
    neighbours: 0                # 0: the policy's graph k
    hop_deadline: 0.03           # s a round waits for neighbours before leaving them out
    # robot_radius: 0.15         # m; unset: the policy's (0.1 m); set your robot's radius + margin
    shield: true
    use_sim_time: false
