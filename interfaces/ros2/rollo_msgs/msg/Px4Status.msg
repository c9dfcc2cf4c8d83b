# Generated from rollo's `Px4Status` (rollo.Px4Status.v1); do not edit.
#
# The PX4 driver's view of PX4 and of its own output.

# Common header.
rollo_msgs/Header header

# PX4's `arming_state` (1 disarmed, 2 armed; 0 not heard yet).
uint32 arming_state

# PX4's `nav_state` (14 offboard).
uint32 nav_state

# 1 while PX4 reports a failsafe.
uint32 failsafe

# 1 while the offboard heartbeat streams.
uint32 heartbeat

# 1 while the motors are driven; 0 while disarmed (NaN).
uint32 driving

# Why disarmed (0 driven, 1 no command yet, 2 stopped, 3 PX4
# silent, 4 command timeout, 5 safe output, 6 bad command).
uint32 disarmed_reason

# The last request handled ([`px4_request`] code; 0 none).
uint32 last_request

# Its `request_id`.
uint32 last_request_id

# IMU samples taken from PX4 (count).
uint64 imu_samples

# Samples from PX4 refused (count, every topic and reason).
uint64 refused

# The measured IMU rate over the last second (Hz).
float64 imu_rate_hz
