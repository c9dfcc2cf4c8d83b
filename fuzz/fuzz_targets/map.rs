//! The `.rmap` reader on arbitrary bytes: an error naming the byte, or a
//! map whose jets can be asked for.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| rollo_cloud::spline::SplineMap::exercise(data));
