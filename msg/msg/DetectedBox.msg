# One box found by perception in the source area.
# Sizes are metres; the pose is the box centre in the world frame, with the box's
# local x, y, z axes along size.x, size.y, size.z.

int32 id                      # stable id within a scene; matches PrecedenceEdge src/dst
geometry_msgs/Vector3 size    # full extents along the box's local axes (m)
geometry_msgs/Pose pose       # world_T_box: centre and orientation (world frame)
bool[3] uncertain             # local extent x, y, z was estimated (not fully visible)
float32 confidence            # detection confidence in [0, 1]
