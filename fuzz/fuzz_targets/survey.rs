//! The survey readers (LAS, LAZ, GeoTIFF) on arbitrary bytes: an error or
//! a cloud of finite points, never a panic.
//!
//! The third-party decoders are run under `catch_unwind` by the readers
//! (a decoder's panic on a malformed file is the reader's error), so the
//! panic hook that aborts at every panic, caught or not, is replaced by a
//! silent one: a panic the readers do not catch still ends the run (the
//! harness aborts on it), with its input kept.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(
    init: std::panic::set_hook(Box::new(|_| {})),
    |data: &[u8]| {
        let _ = rollo_cloud::survey::exercise(data);
    }
);
