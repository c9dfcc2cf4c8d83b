# Generated from rollo's `StateEstimate` (rollo.StateEstimate.v2); do not edit.
#
# The estimator's state estimate: the contract between any estimator and the
# controller.
#
# **The contract.** Any program in any language iceoryx2 binds can be the
# estimator: it publishes this message (type name `rollo.StateEstimate.v2`)
# on `{prefix}/state/estimate` (a pub-sub service with history 1, buffer 16,
# up to 4 publishers, 8 subscribers, 16 nodes, safe overflow) and, after
# each sample, notifies the event service of the same name. It reads
# `{prefix}/sensors/imu` (woken by that service's event) and
# `{prefix}/sensors/position`, and may ask `{prefix}/terrain/jet` for the
# terrain's jets (rollo's own filter does; the Python example evaluates the
# terrain itself). `estimators/python/rollo_estimator.py` is a complete
# example.
#
# - **Rate and latency**: one estimate per IMU sample (the control rate,
#   1 kHz by default), published before the controller's phase (250 µs after
#   the sample by default); `header.origin_ns` copies the IMU sample's.
# - **Validity**: `flags` must have [`estimate_flags::ALL_VALID`]; values
#   must be finite and `orientation` of unit norm (within 1e-6).
# - **Staleness**, counted in cycles: an estimate older than
#   `controller.stale_estimate_cycles` (20 by default: 20 ms at 1 kHz, where
#   PX4 waits 1 s = 1000 cycles) is stale. A stale, invalid or missing
#   estimate makes the controller **hold**: it publishes a wrench request
#   with τ = 0 and flag `HOLD` (the allocator then gives the safe output),
#   counts why, and resumes on the first good estimate (one cycle).
# - **Identity**: `estimator_id` names the estimator. The controller
#   listens to one estimator at a time; another's estimates are rejected and
#   counted (`conflicting_estimates`) while the current one is fresh; once it
#   has been silent for the staleness bound and another has published that
#   many estimates in a row, the other takes over (a hot swap; the gap is
#   reported in cycles as `last_gap_cycles`; control resumes on the new
#   one's `stale_estimate_cycles`-th estimate, reported as
#   `max_recovery_samples` sample periods after its first — that bound
#   − 1 when it answers every sample — and `max_recovery_cycles`).

# Common header; `origin_ns` is the IMU sample's.
rollo_msgs/Header header

# Scenario time the estimate is valid at (s).
float64 sample_time_s

# Contact point r_C (m, inertial).
float64[3] contact

# Centre r_P (m, inertial).
float64[3] centre

# Orientation [w, x, y, z], body to inertial (unit norm).
float64[4] orientation

# Angular velocity ω (rad/s, inertial).
float64[3] omega

# Contact-point velocity [ẋ_C, ẏ_C] (m/s, inertial).
float64[2] contact_velocity

# Spin about the normal ψ (rad).
float64 psi

# Variance of the contact point x, y (m²) and of ψ (rad²).
float64[3] position_variance

# Variance of the orientation error about inertial x, y, z (rad²).
float64[3] orientation_variance

# Variance of ω per inertial axis ((rad/s)²).
float64[3] omega_variance

# Full covariance of [x_C (m), y_C (m), θ_x, θ_y, θ_z (rad)], row-major
# 5×5: the contact point and the orientation error about the inertial
# axes (q_true = Exp(θ) ⊗ q). An estimator without cross terms puts its
# variances on the diagonal; all zero means not given.
float64[25] covariance

# Estimated gyro bias (rad/s, body); zero if the estimator has none.
float64[3] gyro_bias

# Estimated accelerometer bias (m/s², body); zero if none.
float64[3] accel_bias

# [`estimate_flags`] bits: `ALL_VALID` for an estimate to act on; an
# invalid one (a sample the estimator could not use) clears them and
# sets its reason (`REASONS`), so every sample is answered.
uint32 flags

# Identity of the estimator that published this (chosen by the estimator).
uint32 estimator_id
