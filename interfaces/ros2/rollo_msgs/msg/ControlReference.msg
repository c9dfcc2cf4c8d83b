# Generated from rollo's `ControlReference` (rollo.ControlReference.v1); do not edit.
#
# The reference the controller tracks at one cycle.

# Common header.
rollo_msgs/Header header

# Scenario time (s).
float64 sample_time_s

# 0: angular velocity (value = ω_d in rad/s, rate = ω̇_d in rad/s²,
# inertial); 1: contact point (value = θ_d = [x, y, ψ] in m, m, rad;
# rate = θ̇_d; acceleration = θ̈_d).
uint32 mode

# Padding (zero).
uint32 reserved

# ω_d or θ_d.
float64[3] value

# ω̇_d or θ̇_d.
float64[3] rate

# 0 or θ̈_d.
float64[3] acceleration
