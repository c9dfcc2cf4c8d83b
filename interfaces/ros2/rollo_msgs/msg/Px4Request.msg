# Generated from rollo's `Px4Request` (rollo.Px4Request.v1); do not edit.
#
# An operator's request to the PX4 driver.

# Common header.
rollo_msgs/Header header

# [`px4_request`] code.
uint32 request

# The sender's number for it (count), echoed in [`Px4Status::last_request_id`].
uint32 request_id
