"""pybullet packing cell: casually stacked boxes, containers, two RGBD cameras, UR5e with suction."""
