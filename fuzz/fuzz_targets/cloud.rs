//! The point-cloud readers (PLY, PCD, XYZ) on arbitrary bytes: an error or
//! a cloud of finite points, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&which, bytes)) = data.split_first() else {
        return;
    };
    let name = ["f.ply", "f.pcd", "f.xyz", "f.csv"][usize::from(which) % 4];
    if let Ok(c) = rollo_cloud::read::parse_cloud(std::path::Path::new(name), bytes) {
        assert!(c.points.iter().flatten().all(|v| v.is_finite()));
    }
});
