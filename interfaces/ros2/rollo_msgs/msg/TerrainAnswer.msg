# Generated from rollo's `TerrainAnswer` (rollo.TerrainAnswer.v2); do not edit.
#
# The answer to a [`TerrainQuery`].

# Common header; `origin_ns` copies the query's.
rollo_msgs/Header header

# The query's sequence number (count).
uint64 query_sequence

# Query x (m, inertial).
float64 x

# Query y (m, inertial).
float64 y

# The jet: h (m), h_x, h_y, h_xx, h_xy, h_yy (1/m), h_xxx, h_xxy, h_xyy, h_yyy (1/m²).
float64[10] jet

# Uncertainty of h (m, one standard deviation; 0 for analytic terrains).
float64 height_std_m

# Largest principal curvature at the point (1/m, positive concave up).
float64 max_curvature

# [`terrain_status`] code.
uint32 status

# Padding (zero).
uint32 reserved

# The frame of x, y and the jet: where the robot's inertial frame
# has its origin in the served map's source coordinates [x, y, z]
# (m; a survey's UTM easting, northing, height). 0 for an analytic
# terrain, and for a map fitted in the inertial frame itself.
float64[3] frame_origin
