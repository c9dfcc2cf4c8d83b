# Generated from rollo's `PathCommand` (rollo.PathCommand.v1); do not edit.
#
# A new path for the controller (from a ground station, through the
# gateway): taken at the first control cycle whose sample time is at or
# after `start_time_s`, where the path's own time starts (s = t −
# `start_time_s`). The controller keeps its gains and law; a kind the
# law cannot follow is refused and counted.

# Common header.
rollo_msgs/Header header

# Scenario time at which the path starts (s).
float64 start_time_s

# [`path_kind`] code.
uint32 kind

# The sender's number for this command (count), echoed in the
# controller's report.
uint32 command_id

# The kind's parameters ([`path_kind`]); unused ones zero.
float64[6] parameters
