# Generated from rollo's `Header` (rollo.Header.v1); do not edit.
#
# The header every message starts with.

# Publisher's sequence number, +1 per message (count).
uint64 seq

# When this message was published (ns, CLOCK_MONOTONIC).
uint64 publish_ns

# When the sensor sample this message derives from was taken (ns,
# CLOCK_MONOTONIC); travels unchanged from the IMU sample to the rotor
# command, so end-to-end latency is measurable at the end of the chain.
uint64 origin_ns
