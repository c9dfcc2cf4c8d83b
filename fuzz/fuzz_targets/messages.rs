//! The receivers' checks on arbitrary message bytes (every message is
//! plain data, so any bytes are a message) and on arbitrary sequences:
//! what a check admits is finite and in range, and what an inbox admits
//! from one publisher is strictly increasing.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| rollo_interfaces::validate::exercise(data));
