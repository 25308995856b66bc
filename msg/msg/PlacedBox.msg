# One box the cell really packed: where it rests in its container, in grid units of the packing core.
# The cell orchestrator appends one per successful place; the policy replays them after a restart.

int32 container_index      # which container (0 = the first one opened)
uint8 packing_state        # 0..5, as in PickPlan
int32[3] corner            # min corner (x, y, z) in the container grid frame (grid units)
int32[3] extent            # extent along container x, y, z (grid units)
geometry_msgs/Vector3 size # the box's extents along its own local axes as perceived at the pick (m)
int32 pick_index           # order of the pick in the episode, 0-based (also the box's colour in pictures)
