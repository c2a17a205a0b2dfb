"""The bringup package's ROS 2 node: the Foxglove bridge (:mod:`.foxglove_node`)."""
