//! The map store: map files from the far side checked, written into the run
//! folder's `maps/` and announced.

use std::path::Path;

use anyhow::{Context, Result};
use rollo_interfaces::validate::{self as contract};
use rollo_interfaces::{Header, MapUpdate, fnv1a64, map_file_name};
use rollo_runtime::clock::now_ns;

/// The next map generation: after every map already in `dir`.
pub(crate) fn next_generation(dir: &Path) -> u64 {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return 1;
    };
    rd.filter_map(|e| {
        let n = e.ok()?.file_name().into_string().ok()?;
        n.strip_prefix("map-")?
            .strip_suffix(".rmap")?
            .parse::<u64>()
            .ok()
    })
    .max()
    .map_or(1, |g| g + 1)
}

/// Checks a map file's bytes, writes them as `maps/map-{generation}.rmap`
/// (written aside and renamed: the server never sees half a file) and
/// returns the update that announces it.
pub fn store_map(maps: &Path, generation: u64, bytes: &[u8]) -> Result<MapUpdate> {
    let name = map_file_name(generation);
    let path = maps.join(&name);
    if bytes.len() as u64 > contract::limits::MAP_BYTES {
        anyhow::bail!(
            "map of {} bytes: larger than the contract's limit",
            bytes.len()
        );
    }
    rollo_cloud::spline::SplineMap::from_bytes(&path, bytes)?;
    std::fs::create_dir_all(maps).with_context(|| format!("creating {}", maps.display()))?;
    let tmp = maps.join(format!("{name}.part"));
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("renaming to {}", path.display()))?;
    let now = now_ns();
    Ok(MapUpdate {
        header: Header::new(generation, now, now),
        generation,
        checksum: fnv1a64(bytes),
        size_bytes: bytes.len() as u64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_are_checked_then_stored_whole_and_numbered() {
        let dir = tempfile::tempdir().unwrap();
        let maps = dir.path().join("maps");
        assert_eq!(next_generation(&maps), 1);
        let e = store_map(&maps, 1, b"not a map").unwrap_err();
        assert!(format!("{e:#}").contains("map-1.rmap"), "{e:#}");
        assert!(!maps.join("map-1.rmap").exists(), "nothing stored");
        let pts: Vec<[f64; 3]> = (0..400)
            .map(|i| {
                let (x, y) = ((i % 20) as f64 * 0.1, (i / 20) as f64 * 0.1);
                [x, y, 0.1 * x * y]
            })
            .collect();
        let (map, _) = rollo_cloud::spline::fit(
            &pts,
            &rollo_cloud::spline::FitOptions {
                knot_spacing: Some(0.5),
                ..Default::default()
            },
        )
        .unwrap();
        let f = dir.path().join("m.rmap");
        map.save(&f).unwrap();
        let bytes = std::fs::read(&f).unwrap();
        let u = store_map(&maps, 1, &bytes).unwrap();
        assert_eq!(
            (u.generation, u.size_bytes, u.checksum),
            (1, bytes.len() as u64, fnv1a64(&bytes))
        );
        assert_eq!(std::fs::read(maps.join("map-1.rmap")).unwrap(), bytes);
        assert_eq!(next_generation(&maps), 2);
        assert!(!maps.join("map-1.rmap.part").exists());
    }
}
