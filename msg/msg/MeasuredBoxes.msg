# Boxes the cell measured while held and left where they lie (tapnet_perception.measured_boxes): source
# perception puts each in place of the detection that shows its top, with its extents certain.

std_msgs/Header header
uint32 revision               # increases with every change; SourceScene.measurements_revision names the one applied
DetectedBox[] boxes           # measured size and world pose where the box lies; ids are the cell's own
