# One precedence constraint between two source boxes: src must be handled before dst.
# MB: src lies on top of dst (src must be moved first).
# XAB, YAB, ZAB: src blocks the access of dst along the world x, y or z axis from
# the face given by side.

uint8 MB=0
uint8 XAB=1
uint8 YAB=2
uint8 ZAB=3

uint8 kind      # one of the constants above
int32 src       # DetectedBox.id that must go first
int32 dst       # DetectedBox.id that waits for src
int8 side       # -1 negative face, +1 positive face of dst's blocked axis; 0 for MB
