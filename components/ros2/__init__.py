"""``ddr-ros2``: the stack as a ROS 2 graph through rmw_zenoh's wire format (no ROS installed)."""
