"""gpg_ros: the robot side of the ROS 2 runtime: robot_agent, agent_host, the bag recorder, gpg-swarm, gpg-analyze."""
