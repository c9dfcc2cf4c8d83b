# Generated from rollo's `RotorCommand` (rollo.RotorCommand.v1); do not edit.
#
# Rotor thrust commands (the driver contract of the actuators).

# Common header; `origin_ns` is the wrench request's.
rollo_msgs/Header header

# Scenario time of the estimate behind it (s).
float64 sample_time_s

# The wrench request's sequence number (count).
uint64 wrench_sequence

# Thrust of each rotor (N, along its axis).
float64[6] thrust

# τ − Gᵀ A f, the part of the request not produced (same units as τ).
float64[3] unallocated

# Predicted normal contact force λ·n with these thrusts (N; NaN if unknown).
float64 predicted_normal_force

# Predicted tangential contact force |λ_t| (N; NaN if unknown).
float64 predicted_tangential_force

# [`rotor_flags`] bits.
uint32 flags

# Bit i set: rotor i at its lower thrust bound.
uint32 at_lower

# Bit i set: rotor i at its upper thrust bound.
uint32 at_upper

# Allocator iterations used (count).
uint32 iterations
