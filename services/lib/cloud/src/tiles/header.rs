//! The tiled map's header: its fields, sizes and layout (see the module above).

use std::path::Path;

use crate::spline::MapFileError;
use crate::spline::file::Fields;

/// The first 8 bytes of a tiled map.
pub const MAGIC: &[u8; 8] = b"ROLLOTIL";
pub(super) const VERSION: u32 = 1;
pub(super) const PAGE: usize = 4096;
pub(super) const FIXED_HEADER: usize = 128;
/// Default cells a tile side.
pub const DEFAULT_TILE: usize = 64;
/// Most cells a tile side.
pub const MAX_TILE: usize = 1024;

/// What a tiled map is, apart from its tiles.
#[derive(Debug, Clone, PartialEq)]
pub struct TiledHeader {
    /// Where the map's local frame has its origin, in the source's
    /// coordinates [x, y, z] (m).
    pub origin: [f64; 3],
    /// The source's CRS (OGC WKT or `EPSG:{code}`), if it said.
    pub crs: Option<String>,
    /// x of the grid's corner (m, local).
    pub x0: f64,
    /// y of the grid's corner (m, local).
    pub y0: f64,
    /// Knot spacing (m).
    pub h: f64,
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Cells a tile side.
    pub tile: usize,
    /// Points needed in the 3 × 3 cells around a query.
    pub min_points: u32,
    /// Relative smoothing λ used.
    pub smoothing: f64,
    /// Noise estimate σ̂ (m).
    pub noise_std: f64,
}

impl TiledHeader {
    /// Tiles along x and y.
    pub fn tiles(&self) -> [usize; 2] {
        [self.nx.div_ceil(self.tile), self.ny.div_ceil(self.tile)]
    }

    pub(super) fn coef_side(&self) -> usize {
        self.tile + 3
    }

    /// Bytes of one tile record.
    pub fn tile_bytes(&self) -> usize {
        let t = self.tile;
        (self.coef_side().pow(2) * 8 + t * t * 8).next_multiple_of(PAGE)
    }

    pub(super) fn header_bytes(&self) -> usize {
        (FIXED_HEADER + self.crs.as_deref().map_or(0, str::len)).next_multiple_of(PAGE)
    }

    /// Bytes of the whole file.
    pub fn file_bytes(&self) -> usize {
        let [tx, ty] = self.tiles();
        self.header_bytes() + tx * ty * self.tile_bytes()
    }

    /// The frame the map serves, in words.
    pub fn frame(&self) -> String {
        crate::spline::frame_words(self.origin, self.crs.as_deref())
    }

    /// The extent [x_min, x_max, y_min, y_max] (m, local).
    pub fn extent(&self) -> [f64; 4] {
        [
            self.x0,
            self.x0 + self.nx as f64 * self.h,
            self.y0,
            self.y0 + self.ny as f64 * self.h,
        ]
    }

    pub(super) fn encode(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(self.header_bytes());
        b.extend_from_slice(MAGIC);
        b.extend(VERSION.to_le_bytes());
        b.extend(self.min_points.to_le_bytes());
        for v in [self.x0, self.y0, self.h] {
            b.extend(v.to_le_bytes());
        }
        for v in [self.nx, self.ny, self.tile] {
            b.extend((v as u64).to_le_bytes());
        }
        for v in [self.smoothing, self.noise_std] {
            b.extend(v.to_le_bytes());
        }
        for v in self.origin {
            b.extend(v.to_le_bytes());
        }
        let crs = self.crs.as_deref().unwrap_or("").as_bytes();
        b.extend((crs.len() as u32).to_le_bytes());
        b.extend(0u32.to_le_bytes());
        b.extend((self.header_bytes() as u64).to_le_bytes());
        b.extend((self.tile_bytes() as u64).to_le_bytes());
        debug_assert_eq!(b.len(), FIXED_HEADER);
        b.extend_from_slice(crs);
        b.resize(self.header_bytes(), 0);
        b
    }

    pub(super) fn decode(path: &Path, b: &[u8]) -> Result<Self, MapFileError> {
        let f = Fields { path, b };
        if f.take(0, 8)? != MAGIC {
            return Err(f.bad(0, "not a rollo tiled map (magic `ROLLOTIL`)".into()));
        }
        let version = f.u32_at(8)?;
        if version != VERSION {
            return Err(f.bad(8, format!("version {version}, this build reads {VERSION}")));
        }
        let (x0, y0, h) = (f.f64_at(16)?, f.f64_at(24)?, f.f64_at(32)?);
        if !(x0.is_finite() && y0.is_finite() && h.is_finite() && h > 0.0) {
            return Err(f.bad(16, format!("grid origin ({x0}, {y0}) m, spacing {h} m")));
        }
        let (nx, ny, tile) = (f.u64_at(40)?, f.u64_at(48)?, f.u64_at(56)?);
        if nx == 0 || ny == 0 || nx > 10_000_000 || ny > 10_000_000 {
            return Err(f.bad(40, format!("{nx} × {ny} cells")));
        }
        if !(4..=MAX_TILE as u64).contains(&tile) {
            return Err(f.bad(56, format!("tiles of {tile} cells (4 to {MAX_TILE})")));
        }
        let origin = [f.f64_at(80)?, f.f64_at(88)?, f.f64_at(96)?];
        if !origin.iter().all(|v| v.is_finite()) {
            return Err(f.bad(80, format!("frame origin {origin:?} m")));
        }
        let len = f.u32_at(104)? as usize;
        if len > crate::spline::MAX_CRS_BYTES {
            return Err(f.bad(104, format!("a CRS of {len} bytes")));
        }
        let text = std::str::from_utf8(f.take(FIXED_HEADER, len)?).map_err(|e| {
            f.bad(
                FIXED_HEADER + e.valid_up_to(),
                "the CRS is not UTF-8".into(),
            )
        })?;
        let header = TiledHeader {
            origin,
            crs: (!text.is_empty()).then(|| text.to_string()),
            x0,
            y0,
            h,
            nx: nx as usize,
            ny: ny as usize,
            tile: tile as usize,
            min_points: f.u32_at(12)?,
            smoothing: f.f64_at(64)?,
            noise_std: f.f64_at(72)?,
        };
        for (at, field, want) in [
            (112, "header_bytes", header.header_bytes()),
            (120, "tile_bytes", header.tile_bytes()),
        ] {
            let got = f.u64_at(at)?;
            if got != want as u64 {
                return Err(f.bad(at, format!("{field} {got}, the header implies {want}")));
            }
        }
        Ok(header)
    }
}
