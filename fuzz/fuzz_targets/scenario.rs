//! Scenario overrides (`--param key=value`, one per line) on arbitrary
//! text: an error naming the key, or a scenario that builds.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| rollo_runtime::scenario::exercise(data));
