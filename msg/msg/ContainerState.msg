# Occupancy of one target container, in grid units of the packing core.

std_msgs/Header header
uint32 sequence
int32 container_index
float32 metres_per_unit    # one grid unit in metres
int32 length               # grid units along container x
int32 width                # grid units along container y
int32 height               # grid units along container z
int32[] heightmap          # row-major length x width: heightmap[i * width + j] is the top at cell (i, j)
EMS[] ems                  # current empty maximal spaces
