# The policy's decision for one box: how to pick it and where to put it.
# Packing state s = 2 * a + r (same convention as tapnet_perception.boxes): the box's local
# axis a ends up vertical and is the grasped axis; r turns the box 90 degrees about it.
# Poses are TCP (suction cup contact) targets in the world frame, metres.

int32 box_id                  # DetectedBox.id
uint8 packing_state           # 0..5
uint8 grasp_axis              # local axis the cup grasps along: 0 = X, 1 = Y, 2 = Z (equals packing_state / 2)
int8 grasp_side               # face along grasp_axis: +1 positive, -1 negative
geometry_msgs/Pose pick_pose  # world_T_tool at pick
geometry_msgs/Pose place_pose # world_T_tool at release
int32 container_index         # target container
EMS ems                       # the empty maximal space the box is placed into (grid units)
float32 score                 # policy score of this choice (higher is better)
int32[3] slot_corner          # where the box comes to rest: min corner in the container grid frame (grid units)
int32[3] slot_extent          # its extent along container x, y, z in that state (grid units)
geometry_msgs/Vector3 box_size  # perceived extents of the box along its local axes (m)
geometry_msgs/Pose box_pose   # perceived world_T_box at the pick
geometry_msgs/Pose placed_box_pose  # planned world_T_box at rest in the container
