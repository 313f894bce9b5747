"""gpg_ros: ROS 2 runtime part, see ARCHITECTURE.md (lands with the ROS runtime issue)."""
