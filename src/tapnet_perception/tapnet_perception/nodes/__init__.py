"""ROS 2 nodes of tapnet_perception: thin wrappers that convert messages to core types, call the core, convert back."""
