# Evaluation only: what the simulator knows and no real sensor gives. Never an input of the policy.

std_msgs/Header header        # stamp of the capture it belongs to
int32 episode
DetectedBox[] boxes           # every box: id = simulator box id, true size (m) and pose (world frame)
int32[] location              # per box: -1 in the source area, k >= 0 in container k, -2 elsewhere (dropped)
float32 metres_per_unit
