# Generated from rollo's `WaypointCommand` (rollo.WaypointCommand.v1); do not edit.
#
# A new trajectory through timed waypoints: x, y of the contact point
# and ψ, at times of the path's own clock, which starts at scenario
# time `start_time_s`. The first `count` entries of each array are
# used; the rest are zero.

# Common header.
rollo_msgs/Header header

# Scenario time at which the path starts (s).
float64 start_time_s

# The sender's number for this command (count), echoed in the
# controller's report.
uint32 command_id

# Waypoints used, 2 to [`MAX_WAYPOINTS`] (count).
uint32 count

# Each waypoint's time on the path's own clock (s), strictly increasing.
float64[32] t

# Contact point x (m, inertial).
float64[32] x

# Contact point y (m, inertial).
float64[32] y

# Spin about the normal ψ (rad).
float64[32] psi
