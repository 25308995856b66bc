"""Workspace state analysis (paper sec. 3.1): box types and packing states, container height map, EMS, precedence, RGBD box detection."""
