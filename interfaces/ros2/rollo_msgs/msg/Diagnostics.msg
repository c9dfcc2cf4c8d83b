# Generated from rollo's `Diagnostics` (rollo.Diagnostics.v1); do not edit.
#
# Per-process health and counters, 10 Hz.

# Common header.
rollo_msgs/Header header

# Process name, UTF-8, zero padded.
uint8[16] process

# Cycles or messages handled (count).
uint64 handled

# Inputs rejected as non-finite, out of range or malformed (count).
uint64 rejected

# Inputs rejected as stale or out of sequence (count).
uint64 stale

# Deadline misses (count).
uint64 deadline_misses

# Fallbacks taken (terrain Taylor fallback, safe output) (count).
uint64 fallbacks

# Latency percentiles p50, p99, p99.9, p99.99, max of the process's main
# histogram (µs): cycle time for the controller, end-to-end for the allocator.
float64[5] latency_us
