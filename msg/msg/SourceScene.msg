# Everything the policy needs to know about the source area at one instant.

std_msgs/Header header        # stamp of the depth images; frame_id "world"
uint32 sequence               # increases by one per published scene; GetNextPick refers to it
DetectedBox[] boxes
PrecedenceEdge[] edges        # precedence graph over boxes[].id
uint32 measurements_revision  # the MeasuredBoxes revision applied to boxes (0: none received)
