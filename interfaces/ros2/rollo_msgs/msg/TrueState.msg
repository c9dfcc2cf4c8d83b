# Generated from rollo's `TrueState` (rollo.TrueState.v1); do not edit.
#
# The plant's true state (simulation only).

# Common header.
rollo_msgs/Header header

# Scenario time (s).
float64 sample_time_s

# Plant step index (count).
uint64 step

# Contact point r_C (m, inertial).
float64[3] contact

# Centre r_P (m, inertial).
float64[3] centre

# Orientation [w, x, y, z], body to inertial.
float64[4] orientation

# Angular velocity ω (rad/s, inertial).
float64[3] omega

# Contact-point velocity [ẋ_C, ẏ_C] (m/s, inertial).
float64[2] contact_velocity

# Spin about the normal ψ (rad).
float64 psi

# Normal contact force λ·n (N).
float64 normal_force

# Tangential contact force |λ_t| (N).
float64 tangential_force

# 1 on the plant's last sample of a lockstep run, else 0.
uint32 done

# Padding (zero).
uint32 reserved
