# Layered over cell.yaml for a cell with the arm: tapnet-cell --params config/cell.yaml config/far-wall-margin.yaml
# The policy's container ends one grid unit (4 mm) short of the far wall (+y, where the UR5e is stretched and
# its straight place line bows outwards), so no slot is flush with that wall; the cell still scores C against
# the whole container. Over 6 simulated episodes it halved the grasps without a motion (README, ROS graph).
policy:
  ros__parameters:
    container_size_units: [100, 99, 100]
