//! The survey readers (LAS, LAZ, GeoTIFF) on arbitrary bytes: an error or
//! a cloud of finite points, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = rollo_cloud::survey::exercise(data);
});
