# An empty maximal space in a container, in integer grid units of the packing core
# (ContainerState.metres_per_unit converts to metres). Corner is the minimum
# (x, y, z) corner; extents are along the container's x (length), y (width), z (height).

int32 x
int32 y
int32 z
int32 length
int32 width
int32 height
int32 container_index   # which container this space belongs to
