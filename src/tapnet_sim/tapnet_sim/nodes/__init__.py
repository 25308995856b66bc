"""ROS 2 nodes of tapnet_sim: thin wrappers that convert messages to core types, call the core, convert back."""
