# Generated from rollo's `PositionFix` (rollo.PositionFix.v1); do not edit.
#
# A pose fix of the sphere's centre from an external positioning system
# (motion capture, or the plant in simulation).

# Common header; `origin_ns` is the fix time.
rollo_msgs/Header header

# Scenario time of the fix (s).
float64 sample_time_s

# Centre of the sphere r_P (m, inertial).
float64[3] position

# Orientation [w, x, y, z], body to inertial; valid when `has_orientation` is 1.
float64[4] orientation

# Standard deviation of each position component (m).
float64 position_std_m

# Standard deviation of the orientation, per axis (rad).
float64 orientation_std_rad

# 1 when `orientation` is valid, 0 when the fix is position only.
uint32 has_orientation

# Padding (zero).
uint32 reserved
