//! The `.rmap` reader on arbitrary bytes: an error naming the byte, or a
//! map whose jets can be asked for.
#![no_main]
use libfuzzer_sys::fuzz_target;
use rollo_model::terrain::Terrain;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = rollo_cloud::spline::SplineMap::from_bytes(std::path::Path::new("f.rmap"), data) {
        let [x0, x1, y0, y1] = m.extent();
        let _ = m.jet(0.5 * (x0 + x1), 0.5 * (y0 + y1));
        let _ = m.jet(x1 + 1.0, y1 + 1.0);
    }
});
