//! The deployment parser on arbitrary text: an error, or a deployment that
//! validates and survives a TOML round trip unchanged.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| rollo_runtime::config::exercise(data));
