# Generated from rollo's `ImuSample` (rollo.ImuSample.v1); do not edit.
#
# An IMU sample: gyro and accelerometer, body frame.

# Common header; `origin_ns` is the sample time.
rollo_msgs/Header header

# Scenario time of the sample (s): the plant's simulated clock, or the
# driver's time since the set started.
float64 sample_time_s

# Angular velocity (rad/s, body frame), with the configured bias and noise.
float64[3] gyro

# Specific force a − g (m/s², body frame), with the configured bias and noise.
float64[3] accel
