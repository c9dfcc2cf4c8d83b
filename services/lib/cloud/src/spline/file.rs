//! The `.rmap` file: the map's binary form.

use std::path::{Path, PathBuf};

use rollo_model::terrain::Terrain;

use super::SplineMap;

const MAGIC: &[u8; 8] = b"ROLLOMAP";
/// Version 2 adds the frame (origin, CRS) after version 1's header; version
/// 1 files (origin 0, no CRS) still load.
const VERSION: u32 = 2;
/// The longest CRS text kept (a WKT2 of a projected CRS is about 1.5 kB).
pub const MAX_CRS_BYTES: usize = 64 * 1024;

/// Why a map file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum MapFileError {
    /// I/O.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause (in the message, not chained: it would print twice).
        cause: std::io::Error,
    },
    /// The content is wrong at a byte.
    #[error("{path}: byte {offset}: {message}")]
    Bad {
        /// The file.
        path: PathBuf,
        /// Byte offset.
        offset: usize,
        /// What is wrong.
        message: String,
    },
}

/// The little-endian fields of a map file's bytes: each read names the
/// file and the byte when it fails (both map kinds' readers).
pub(crate) struct Fields<'a> {
    pub path: &'a Path,
    pub b: &'a [u8],
}

impl Fields<'_> {
    /// An error at byte `offset`.
    pub fn bad(&self, offset: usize, message: String) -> MapFileError {
        MapFileError::Bad {
            path: self.path.to_path_buf(),
            offset,
            message,
        }
    }

    /// `n` bytes at `at`, or an error where the file ends.
    pub fn take(&self, at: usize, n: usize) -> Result<&[u8], MapFileError> {
        self.b.get(at..at + n).ok_or_else(|| {
            self.bad(
                self.b.len(),
                format!("the file ends; {n} more bytes expected"),
            )
        })
    }

    pub fn u32_at(&self, at: usize) -> Result<u32, MapFileError> {
        self.take(at, 4)
            .map(|s| u32::from_le_bytes(s.try_into().expect("4")))
    }

    pub fn u64_at(&self, at: usize) -> Result<u64, MapFileError> {
        self.take(at, 8)
            .map(|s| u64::from_le_bytes(s.try_into().expect("8")))
    }

    pub fn f64_at(&self, at: usize) -> Result<f64, MapFileError> {
        self.take(at, 8)
            .map(|s| f64::from_le_bytes(s.try_into().expect("8")))
    }
}

impl SplineMap {
    /// Writes the map in its binary form (`.rmap`: little endian, loads
    /// with one read and no parsing).
    pub fn save(&self, path: &Path) -> Result<(), MapFileError> {
        let mut b = Vec::with_capacity(80 + self.coef.len() * 8 + self.support.len() * 8);
        b.extend_from_slice(MAGIC);
        b.extend(VERSION.to_le_bytes());
        b.extend(self.min_points.to_le_bytes());
        for v in [self.x0, self.y0, self.h] {
            b.extend(v.to_le_bytes());
        }
        b.extend((self.nx as u64).to_le_bytes());
        b.extend((self.ny as u64).to_le_bytes());
        b.extend(self.smoothing.to_le_bytes());
        b.extend(self.noise_std.to_le_bytes());
        for v in self.origin {
            b.extend(v.to_le_bytes());
        }
        let crs = self.crs.as_deref().unwrap_or("").as_bytes();
        if crs.len() > MAX_CRS_BYTES {
            return Err(MapFileError::Bad {
                path: path.to_path_buf(),
                offset: 104,
                message: format!("a CRS of {} bytes, at most {MAX_CRS_BYTES}", crs.len()),
            });
        }
        b.extend((crs.len() as u32).to_le_bytes());
        b.extend(0u32.to_le_bytes());
        b.extend_from_slice(crs);
        b.resize(b.len().next_multiple_of(8), 0);
        for c in &self.coef {
            b.extend(c.to_le_bytes());
        }
        for s in &self.support {
            b.extend(s.to_le_bytes());
        }
        for r in &self.residual_ss {
            b.extend(r.to_le_bytes());
        }
        std::fs::write(path, b).map_err(|cause| MapFileError::Io {
            path: path.to_path_buf(),
            cause,
        })
    }

    /// Reads a map written by [`SplineMap::save`]; errors name the byte.
    pub fn load(path: &Path) -> Result<Self, MapFileError> {
        let b = std::fs::read(path).map_err(|cause| MapFileError::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::from_bytes(path, &b)
    }

    /// Parses arbitrary bytes as a map and asks an accepted one for jets
    /// inside and outside: an error or a value, never a panic. The body of
    /// the `map` fuzz target (`fuzz/`) and of its regression test.
    #[doc(hidden)]
    pub fn exercise(data: &[u8]) {
        if let Ok(m) = Self::from_bytes(Path::new("f.rmap"), data) {
            let [x0, x1, y0, y1] = m.extent();
            let _ = m.jet(0.5 * (x0 + x1), 0.5 * (y0 + y1));
            let _ = m.jet(x1 + 1.0, y1 + 1.0);
        }
    }

    /// Parses the bytes of a map file (`path` is named in the errors).
    pub fn from_bytes(path: &Path, b: &[u8]) -> Result<Self, MapFileError> {
        let f = Fields { path, b };
        if f.take(0, 8)? != MAGIC {
            return Err(f.bad(0, "not a rollo map (magic `ROLLOMAP`)".into()));
        }
        let version = f.u32_at(8)?;
        if version != 1 && version != VERSION {
            return Err(f.bad(
                8,
                format!("version {version}, this build reads 1 and {VERSION}"),
            ));
        }
        let min_points = f.u32_at(12)?;
        let (x0, y0, h) = (f.f64_at(16)?, f.f64_at(24)?, f.f64_at(32)?);
        let (nx, ny) = (f.u64_at(40)? as usize, f.u64_at(48)? as usize);
        let (smoothing, noise_std) = (f.f64_at(56)?, f.f64_at(64)?);
        if !(x0.is_finite() && y0.is_finite() && h.is_finite() && h > 0.0) {
            return Err(f.bad(16, format!("grid origin ({x0}, {y0}) m, spacing {h} m")));
        }
        if nx == 0 || ny == 0 || nx > 100_000 || ny > 100_000 {
            return Err(f.bad(40, format!("{nx} × {ny} cells")));
        }
        let (origin, crs, start) = if version == 1 {
            ([0.0; 3], None, 72)
        } else {
            let origin = [f.f64_at(72)?, f.f64_at(80)?, f.f64_at(88)?];
            if !origin.iter().all(|v| v.is_finite()) {
                return Err(f.bad(72, format!("frame origin {origin:?} m")));
            }
            let len = f.u32_at(96)? as usize;
            if len > MAX_CRS_BYTES {
                return Err(f.bad(96, format!("a CRS of {len} bytes, at most {MAX_CRS_BYTES}")));
            }
            let text = std::str::from_utf8(f.take(104, len)?)
                .map_err(|e| f.bad(104 + e.valid_up_to(), "the CRS is not UTF-8".into()))?;
            let crs = (!text.is_empty()).then(|| text.to_string());
            (origin, crs, (104 + len).next_multiple_of(8))
        };
        let nc = (nx + 3) * (ny + 3);
        let cells = nx * ny;
        let end = start + nc * 8 + cells * 8;
        if b.len() != end {
            return Err(f.bad(
                b.len().min(end),
                format!("{} bytes, a {nx} × {ny} map has {end}", b.len()),
            ));
        }
        let coef: Vec<f64> = b[start..start + nc * 8]
            .chunks_exact(8)
            .map(|s| f64::from_le_bytes(s.try_into().expect("8")))
            .collect();
        if let Some(k) = coef.iter().position(|c| !c.is_finite()) {
            return Err(f.bad(start + 8 * k, format!("coefficient {k} is not finite")));
        }
        let s0 = start + nc * 8;
        let support = b[s0..s0 + cells * 4]
            .chunks_exact(4)
            .map(|s| u32::from_le_bytes(s.try_into().expect("4")))
            .collect();
        let residual_ss = b[s0 + cells * 4..end]
            .chunks_exact(4)
            .map(|s| f32::from_le_bytes(s.try_into().expect("4")))
            .collect();
        Ok(Self {
            origin,
            crs,
            x0,
            y0,
            h,
            nx,
            ny,
            coef,
            support,
            residual_ss,
            min_points,
            smoothing,
            noise_std,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn version_1_maps_still_load_with_origin_0_and_version_2_keeps_the_frame() {
        let pts: Vec<[f64; 3]> = (0..400)
            .map(|k| {
                let (x, y) = (f64::from(k % 20) * 0.1, f64::from(k / 20) * 0.1);
                [x, y, 0.1 * x * y]
            })
            .collect();
        let (mut m, _) = super::super::fit(&pts, &Default::default()).unwrap();
        m.origin = [500_000.0, 4_100_000.0, 12.5];
        m.crs = Some("PROJCRS[\"WGS 84 / UTM zone 11N\",ID[\"EPSG\",32611]]".into());
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.rmap");
        m.save(&p).unwrap();
        assert_eq!(SplineMap::load(&p).unwrap(), m);
        assert!(
            m.frame().contains("WGS 84 / UTM zone 11N (EPSG:32611)"),
            "{}",
            m.frame()
        );
        // The same map as version 1 wrote it: no frame block.
        let b = std::fs::read(&p).unwrap();
        let crs_len = u32::from_le_bytes(b[96..100].try_into().unwrap()) as usize;
        let mut v1 = b[..72].to_vec();
        v1[8..12].copy_from_slice(&1u32.to_le_bytes());
        v1.extend_from_slice(&b[(104 + crs_len).next_multiple_of(8)..]);
        let old = SplineMap::from_bytes(Path::new("old.rmap"), &v1).unwrap();
        assert_eq!(old.origin, [0.0; 3]);
        assert_eq!(old.crs, None);
        assert_eq!(old.coef, m.coef);
        // A damaged frame is named by its byte.
        let mut bad = b.clone();
        bad[96..100].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = SplineMap::from_bytes(Path::new("bad.rmap"), &bad).unwrap_err();
        assert!(e.to_string().starts_with("bad.rmap: byte 96:"), "{e}");
    }
}
