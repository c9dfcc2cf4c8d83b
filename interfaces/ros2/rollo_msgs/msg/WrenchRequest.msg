# Generated from rollo's `WrenchRequest` (rollo.WrenchRequest.v2); do not edit.
#
# The controller's request: the generalized force τ = Gᵀ g_p with Gᵀ.

# Common header; `origin_ns` is the estimate's.
rollo_msgs/Header header

# Scenario time of the estimate used (s).
float64 sample_time_s

# The estimate's sequence number (count).
uint64 estimate_sequence

# [`coordinates`] code.
uint32 coordinates

# [`wrench_flags`] bits.
uint32 flags

# τ (N·m for ω coordinates; N, N, N·m for θ_t).
float64[3] generalized_force

# Gᵀ, row-major 3×6 (G = B or B_t): any g_p = [f; m] (N, N·m about the
# centre, inertial) with Gᵀ g_p = τ gives the requested motion.
float64[3] g_transpose

# The orientation the controller used [w, x, y, z], body to inertial.
float64[4] orientation

# Tracking error: ω_d − ω (rad/s) or θ_d − θ_t (m, m, rad).
float64[3] error

# The contact force the requested motion implies without rotors,
# λ₀ = m r̈_P − w − f_d (N, inertial); the rotors' force f_p makes it λ₀ − f_p.
float64[3] contact_force_without_rotors

# Unit normal of the terrain at the contact (inertial).
float64[3] contact_normal

# C = ∂λ/∂τ, row-major 3×3 (N per unit of τ): the contact force of
# λ₀ + C (τ_produced − τ) − f_p when τ is not fully produced (all
# zero: unknown, λ taken as if τ were).
float64[3] contact_force_per_generalized_force
