# Generated from rollo's `MapUpdate` (rollo.MapUpdate.v1); do not edit.
#
# A fitted map (`.rmap`) to serve from now on: written by the gateway
# as `{run folder}/maps/map-{generation}.rmap` ([`map_file_name`]),
# loaded by the terrain-map server off its answer path and swapped in
# between two answers.

# Common header.
rollo_msgs/Header header

# The map's number, +1 per map sent (count).
uint64 generation

# FNV-1a 64 of the file's bytes ([`fnv1a64`]), checked after reading it.
uint64 checksum

# The file's size (bytes).
uint64 size_bytes
