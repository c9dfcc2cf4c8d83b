//! Tiled maps (`.rtiles`): one cubic B-spline surface over a grid too large
//! for one fit or one read, stored as square tiles of `T` cells a side and
//! read through a memory mapping, so only the tiles near the robot are in
//! memory.
//!
//! **One surface.** The whole map is one coefficient grid, (nx + 3) ×
//! (ny + 3) coefficients on one knot grid. A tile stores the (T + 3)²
//! coefficients its cells depend on: its own and a 3-coefficient apron that
//! repeats its neighbours' own. A cell is evaluated from its tile alone, and
//! the coefficients on either side of a tile border are the same numbers, so
//! the surface is C² across tile borders by construction — the same as
//! [`SplineMap`] evaluated on the same coefficients, bit for bit.
//!
//! **Data support.** A tile stores, for each of its cells, the points and
//! the squared residuals of the 3 × 3 cells around it (the whole map's, so
//! the "no data" rule and σ_h need no neighbour tile).
//!
//! **The file.** Little endian: a header of `header_bytes` (a multiple of
//! 4096: the fields, then the CRS), then the tiles row by row (x fastest),
//! each `tile_bytes` long (a multiple of 4096, so a tile can be locked,
//! prefetched and released on its own): coefficients (T + 3)² f64 (m, x
//! fastest), points T² u32, squared residuals T² f32 (m²). Cells and
//! coefficients past the map's edge in the last tiles are 0. A file is
//! written whole under another name and renamed ([`write`]), never changed
//! in place: a mapped file must not change under its reader.
//!
//! **Residency.** [`NearTiles`] says which tiles to keep around the robot's;
//! [`TiledMap::load_tile`] brings one in (locks it when the process may,
//! else reads every page of it) and checks its coefficients are finite,
//! [`TiledMap::release_tile`] lets it go. The terrain-map server does both
//! on a thread of its own, off the answer path.

mod fit;
mod tiling;

pub use fit::{
    DEFAULT_MARGIN, MAX_AUTO_MARGIN, PROBE_POINTS, TiledFitOptions, TiledFitReport, fit_tiled,
    margin_for,
};

use std::path::{Path, PathBuf};

use rollo_model::terrain::{Jet, Terrain, TerrainError};

use crate::spline::file::Fields;
use crate::spline::{MapFileError, SplineMap, local_height_std, locate, patch_jet};

#[cfg(target_endian = "big")]
compile_error!("tiled maps are read in place as little-endian numbers");

/// The first 8 bytes of a tiled map.
pub const MAGIC: &[u8; 8] = b"ROLLOTIL";
const VERSION: u32 = 1;
const PAGE: usize = 4096;
const FIXED_HEADER: usize = 128;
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

    fn coef_side(&self) -> usize {
        self.tile + 3
    }

    /// Bytes of one tile record.
    pub fn tile_bytes(&self) -> usize {
        let t = self.tile;
        (self.coef_side().pow(2) * 8 + t * t * 8).next_multiple_of(PAGE)
    }

    fn header_bytes(&self) -> usize {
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

    fn encode(&self) -> Vec<u8> {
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

    fn decode(path: &Path, b: &[u8]) -> Result<Self, MapFileError> {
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

/// A read-only mapping of a whole file.
struct Mapping {
    ptr: *mut std::ffi::c_void,
    len: usize,
}

// SAFETY: the mapping is read-only and never changes while mapped (the
// file is written whole and renamed, never modified in place): sharing
// `&[u8]` views of it between threads is as safe as sharing a `&[u8]`.
#[allow(unsafe_code)]
unsafe impl Send for Mapping {}
#[allow(unsafe_code)]
unsafe impl Sync for Mapping {}

impl Mapping {
    fn open(path: &Path) -> Result<Self, MapFileError> {
        let io = |cause| MapFileError::Io {
            path: path.to_path_buf(),
            cause,
        };
        let file = std::fs::File::open(path).map_err(io)?;
        let len = file.metadata().map_err(io)?.len() as usize;
        if len == 0 {
            return Err(MapFileError::Bad {
                path: path.to_path_buf(),
                offset: 0,
                message: "the file is empty".into(),
            });
        }
        use rustix::mm::{MapFlags, ProtFlags, mmap};
        // SAFETY: a fresh shared read-only mapping of `len` bytes of an open
        // file; nothing else aliases it mutably (see `Mapping`'s Sync).
        #[allow(unsafe_code)]
        let ptr = unsafe {
            mmap(
                std::ptr::null_mut(),
                len,
                ProtFlags::READ,
                MapFlags::SHARED,
                &file,
                0,
            )
        }
        .map_err(|e| io(e.into()))?;
        Ok(Self { ptr, len })
    }

    fn bytes(&self) -> &[u8] {
        // SAFETY: `ptr..ptr + len` is mapped readable for `self`'s life.
        #[allow(unsafe_code)]
        unsafe {
            std::slice::from_raw_parts(self.ptr.cast::<u8>(), self.len)
        }
    }
}

impl Drop for Mapping {
    fn drop(&mut self) {
        // SAFETY: unmapping the mapping this value owns, once.
        #[allow(unsafe_code)]
        unsafe {
            let _ = rustix::mm::munmap(self.ptr, self.len);
        }
    }
}

/// A tiled map read through a memory mapping.
pub struct TiledMap {
    /// What the map is.
    pub header: TiledHeader,
    path: PathBuf,
    mem: Mapping,
    tiles: [usize; 2],
    tile_bytes: usize,
    header_bytes: usize,
}

impl std::fmt::Debug for TiledMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TiledMap")
            .field("path", &self.path)
            .field("header", &self.header)
            .finish()
    }
}

/// How a tile was brought into memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Residence {
    /// Locked in memory (mlock).
    Locked,
    /// Read page by page (mlock refused); the kernel may still evict it.
    Touched,
}

impl TiledMap {
    /// Maps a tiled map; checks its header and size (its coefficients are
    /// checked tile by tile as tiles are loaded: a whole map is not read).
    pub fn open(path: &Path) -> Result<Self, MapFileError> {
        let mem = Mapping::open(path)?;
        let header = TiledHeader::decode(path, mem.bytes())?;
        let want = header.file_bytes();
        if mem.len != want {
            return Err(MapFileError::Bad {
                path: path.to_path_buf(),
                offset: mem.len.min(want),
                message: format!(
                    "{} bytes, a {} × {} map in tiles of {} has {want}",
                    mem.len, header.nx, header.ny, header.tile
                ),
            });
        }
        Ok(Self {
            tiles: header.tiles(),
            tile_bytes: header.tile_bytes(),
            header_bytes: header.header_bytes(),
            header,
            path: path.to_path_buf(),
            mem,
        })
    }

    /// Tiles along x and y.
    pub fn tiles(&self) -> [usize; 2] {
        self.tiles
    }

    fn record(&self, t: usize) -> &[u8] {
        let at = self.header_bytes + t * self.tile_bytes;
        &self.mem.bytes()[at..at + self.tile_bytes]
    }

    /// Tile `t`'s coefficients, (T + 3)² (m), its points and squared
    /// residuals per cell (T² each, 3 × 3 cells around).
    fn tile(&self, t: usize) -> (&[f64], &[u32], &[f32]) {
        let r = self.record(t);
        let (nc, ncell) = (self.header.coef_side().pow(2), self.header.tile.pow(2));
        let (c, rest) = r.split_at(nc * 8);
        let (n, rest) = rest.split_at(ncell * 4);
        // SAFETY: a record starts page-aligned (header and records are
        // multiples of 4096 in a page-aligned mapping); the coefficients sit
        // at offset 0 (8-aligned), the counts after nc·8 bytes (4-aligned),
        // the residuals after ncell·4 more; every bit pattern is a valid
        // f64, u32 or f32, read as this (little-endian) machine stores them.
        #[allow(unsafe_code)]
        unsafe {
            (
                std::slice::from_raw_parts(c.as_ptr().cast::<f64>(), nc),
                std::slice::from_raw_parts(n.as_ptr().cast::<u32>(), ncell),
                std::slice::from_raw_parts(rest.as_ptr().cast::<f32>(), ncell),
            )
        }
    }

    /// The tile (along x, along y) holding local (x, y), if inside.
    pub fn tile_of(&self, x: f64, y: f64) -> Option<[usize; 2]> {
        let h = &self.header;
        locate(h.x0, h.y0, h.h, h.nx, h.ny, x, y).map(|(i, j, _, _)| [i / h.tile, j / h.tile])
    }

    /// Brings tile `t` (index y · tiles_x + x) into memory and checks its
    /// coefficients: locked when the process may lock memory, else read
    /// page by page. `Err` names a non-finite coefficient.
    pub fn load_tile(&self, t: usize) -> Result<Residence, MapFileError> {
        let r = self.record(t);
        // SAFETY: locking pages of this live mapping; no memory is changed.
        #[allow(unsafe_code)]
        let locked = unsafe { rustix::mm::mlock(r.as_ptr() as *mut _, r.len()) }.is_ok();
        if !locked {
            let mut sum = 0u8;
            for page in r.chunks(PAGE) {
                sum ^= std::hint::black_box(page[0]);
            }
            std::hint::black_box(sum);
        }
        let (c, _, _) = self.tile(t);
        if let Some(k) = c.iter().position(|v| !v.is_finite()) {
            return Err(MapFileError::Bad {
                path: self.path.clone(),
                offset: self.header_bytes + t * self.tile_bytes + 8 * k,
                message: format!("tile {t}: coefficient {k} is not finite"),
            });
        }
        Ok(if locked {
            Residence::Locked
        } else {
            Residence::Touched
        })
    }

    /// Lets tile `t` go: unlocked and dropped from this process's pages (the
    /// kernel keeps it in its page cache while it has room).
    pub fn release_tile(&self, t: usize) {
        let r = self.record(t);
        // SAFETY: unlocking and advising pages of this live read-only
        // mapping; a later read faults them in again from the file.
        #[allow(unsafe_code)]
        unsafe {
            let _ = rustix::mm::munlock(r.as_ptr() as *mut _, r.len());
            let _ = rustix::mm::madvise(
                r.as_ptr() as *mut _,
                r.len(),
                rustix::mm::Advice::LinuxDontNeed,
            );
        }
    }

    /// The frame the map serves, in words.
    pub fn frame(&self) -> String {
        self.header.frame()
    }

    /// The extent [x_min, x_max, y_min, y_max] (m, local).
    pub fn extent(&self) -> [f64; 4] {
        self.header.extent()
    }

    /// The tile and the cell in it of local (x, y), with the offsets.
    fn find(&self, x: f64, y: f64) -> Option<(usize, usize, usize, f64, f64)> {
        let h = &self.header;
        let (i, j, tu, tv) = locate(h.x0, h.y0, h.h, h.nx, h.ny, x, y)?;
        let t = (j / h.tile) * self.tiles[0] + i / h.tile;
        Some((t, i % h.tile, j % h.tile, tu, tv))
    }
}

impl Terrain for TiledMap {
    fn jet(&self, x: f64, y: f64) -> Result<Jet, TerrainError> {
        if !(x.is_finite() && y.is_finite()) {
            return Err(TerrainError::NonFinite { x, y });
        }
        let Some((t, i, j, tu, tv)) = self.find(x, y) else {
            let [x_min, x_max, y_min, y_max] = self.extent();
            return Err(TerrainError::OutsideDomain {
                x,
                y,
                x_min,
                x_max,
                y_min,
                y_max,
            });
        };
        let (coef, points, _) = self.tile(t);
        let n = points[j * self.header.tile + i];
        if n < self.header.min_points {
            return Err(TerrainError::NoData {
                x,
                y,
                points: n,
                needed: self.header.min_points,
            });
        }
        Ok(patch_jet(
            coef,
            self.header.coef_side(),
            i,
            j,
            tu,
            tv,
            self.header.h,
        ))
    }

    fn height_std(&self, x: f64, y: f64) -> f64 {
        let Some((t, i, j, _, _)) = self.find(x, y) else {
            return f64::INFINITY;
        };
        let (_, points, ss) = self.tile(t);
        let k = j * self.header.tile + i;
        local_height_std(points[k], f64::from(ss[k]))
    }
}

/// Writes a tiled map to `path` (whole, under a temporary name, then
/// renamed). `coef(i, j)` is the whole map's coefficient (m; i < nx + 3,
/// j < ny + 3) and `cell(i, j)` a cell's points and squared residuals (m²;
/// i < nx, j < ny); the 3 × 3 sums are made here. Tiles are made row by row,
/// so the callbacks are asked in that order.
pub fn write(
    path: &Path,
    header: &TiledHeader,
    coef: &mut dyn FnMut(usize, usize) -> f64,
    cell: &mut dyn Fn(usize, usize) -> (u32, f32),
) -> Result<(), MapFileError> {
    use std::io::Write;
    let io = |cause| MapFileError::Io {
        path: path.to_path_buf(),
        cause,
    };
    if !(4..=MAX_TILE).contains(&header.tile) {
        return Err(MapFileError::Bad {
            path: path.to_path_buf(),
            offset: 56,
            message: format!("tiles of {} cells (4 to {MAX_TILE})", header.tile),
        });
    }
    let tmp = path.with_extension("rtiles.part");
    let file = std::fs::File::create(&tmp).map_err(io)?;
    let mut out = std::io::BufWriter::with_capacity(1 << 20, file);
    out.write_all(&header.encode()).map_err(io)?;
    let (t, side) = (header.tile, header.coef_side());
    let [tx, ty] = header.tiles();
    let (nx, ny) = (header.nx, header.ny);
    let mut rec = vec![0u8; header.tile_bytes()];
    for tj in 0..ty {
        for ti in 0..tx {
            rec.fill(0);
            let (i0, j0) = (ti * t, tj * t);
            for b in 0..side {
                for a in 0..side {
                    let (i, j) = (i0 + a, j0 + b);
                    if i < nx + 3 && j < ny + 3 {
                        let at = 8 * (b * side + a);
                        rec[at..at + 8].copy_from_slice(&coef(i, j).to_le_bytes());
                    }
                }
            }
            let (n0, s0) = (side * side * 8, side * side * 8 + t * t * 4);
            for b in 0..t {
                for a in 0..t {
                    let (i, j) = (i0 + a, j0 + b);
                    if i >= nx || j >= ny {
                        continue;
                    }
                    let (mut n, mut ss) = (0u32, 0f64);
                    for jj in j.saturating_sub(1)..=(j + 1).min(ny - 1) {
                        for ii in i.saturating_sub(1)..=(i + 1).min(nx - 1) {
                            let (cn, cs) = cell(ii, jj);
                            n = n.saturating_add(cn);
                            ss += f64::from(cs);
                        }
                    }
                    let k = b * t + a;
                    rec[n0 + 4 * k..n0 + 4 * k + 4].copy_from_slice(&n.to_le_bytes());
                    rec[s0 + 4 * k..s0 + 4 * k + 4].copy_from_slice(&(ss as f32).to_le_bytes());
                }
            }
            out.write_all(&rec).map_err(io)?;
        }
    }
    let file = out.into_inner().map_err(|e| io(e.into_error()))?;
    file.sync_all().map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

impl SplineMap {
    /// This map as a tiled map of `tile` cells a side at `path`: the same
    /// surface, jet for jet.
    pub fn save_tiled(&self, path: &Path, tile: usize) -> Result<(), MapFileError> {
        let header = TiledHeader {
            origin: self.origin,
            crs: self.crs.clone(),
            x0: self.x0,
            y0: self.y0,
            h: self.h,
            nx: self.nx,
            ny: self.ny,
            tile,
            min_points: self.min_points,
            smoothing: self.smoothing,
            noise_std: self.noise_std,
        };
        let stride = self.nx + 3;
        write(
            path,
            &header,
            &mut |i, j| self.coef[j * stride + i],
            &mut |i, j| {
                let k = j * self.nx + i;
                (self.support[k], self.residual_ss[k])
            },
        )
    }
}

/// Which tiles to keep in memory: those within `radius` tiles (along x and
/// along y) of the robot's, as it moves.
#[derive(Debug, Clone)]
pub struct NearTiles {
    radius: usize,
    tiles: [usize; 2],
    kept: Vec<bool>,
    centre: Option<[usize; 2]>,
}

impl NearTiles {
    /// For a map of `tiles` tiles, keeping a (2 · radius + 1)² square.
    pub fn new(tiles: [usize; 2], radius: usize) -> Self {
        Self {
            radius,
            tiles,
            kept: vec![false; tiles[0] * tiles[1]],
            centre: None,
        }
    }

    /// The robot is now over tile `centre`: the tiles to bring in and the
    /// tiles to let go (indices y · tiles_x + x), each once.
    pub fn move_to(&mut self, centre: [usize; 2]) -> (Vec<usize>, Vec<usize>) {
        if self.centre == Some(centre) {
            return (Vec::new(), Vec::new());
        }
        self.centre = Some(centre);
        let [tx, ty] = self.tiles;
        let near = |t: usize| {
            let (x, y) = (t % tx, t / tx);
            x.abs_diff(centre[0]) <= self.radius && y.abs_diff(centre[1]) <= self.radius
        };
        let (mut load, mut release) = (Vec::new(), Vec::new());
        let (x0, x1) = (
            centre[0].saturating_sub(self.radius),
            (centre[0] + self.radius).min(tx.saturating_sub(1)),
        );
        let (y0, y1) = (
            centre[1].saturating_sub(self.radius),
            (centre[1] + self.radius).min(ty.saturating_sub(1)),
        );
        for (t, kept) in self.kept.iter_mut().enumerate() {
            if *kept && !near(t) {
                *kept = false;
                release.push(t);
            }
        }
        for y in y0..=y1 {
            for x in x0..=x1 {
                let t = y * tx + x;
                if !self.kept[t] {
                    self.kept[t] = true;
                    load.push(t);
                }
            }
        }
        (load, release)
    }

    /// Tiles kept now.
    pub fn kept(&self) -> usize {
        self.kept.iter().filter(|&&k| k).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_tiles_bring_in_the_square_around_the_robot_and_let_go_what_it_left() {
        let mut n = NearTiles::new([10, 6], 1);
        let (load, release) = n.move_to([0, 0]);
        assert_eq!(load, vec![0, 1, 10, 11]);
        assert!(release.is_empty());
        assert_eq!(n.move_to([0, 0]), (vec![], vec![]));
        let (load, release) = n.move_to([1, 0]);
        assert_eq!(load, vec![2, 12]);
        assert!(release.is_empty());
        let (mut load, mut release) = n.move_to([5, 4]);
        load.sort();
        release.sort();
        assert_eq!(load, vec![34, 35, 36, 44, 45, 46, 54, 55, 56]);
        assert_eq!(release, vec![0, 1, 2, 10, 11, 12]);
        assert_eq!(n.kept(), 9);
        // The far corner: clipped to the map.
        let (load, _) = n.move_to([9, 5]);
        assert_eq!(load, vec![48, 49, 58, 59]);
        assert_eq!(n.kept(), 4);
    }

    fn bowl_map() -> SplineMap {
        let bowl = rollo_model::terrain::AnalyticTerrain::paper_bowl();
        let mut pts = Vec::new();
        for i in 0..90 {
            for j in 0..70 {
                let (x, y) = (f64::from(i) * 0.05, f64::from(j) * 0.05);
                pts.push([x, y, bowl.jet(x, y).unwrap().h]);
            }
        }
        let opts = crate::spline::FitOptions {
            knot_spacing: Some(0.1),
            ..Default::default()
        };
        crate::spline::fit(&pts, &opts).unwrap().0
    }

    #[test]
    fn a_tiled_map_is_the_same_surface_jet_for_jet_and_c2_across_tile_borders() {
        let m = bowl_map();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.rtiles");
        m.save_tiled(&p, 8).unwrap();
        let t = TiledMap::open(&p).unwrap();
        assert_eq!(t.tiles(), [m.nx.div_ceil(8), m.ny.div_ceil(8)]);
        assert!(t.tiles()[0] > 3 && t.tiles()[1] > 3);
        for k in 0..t.tiles()[0] * t.tiles()[1] {
            t.load_tile(k).unwrap();
        }
        let [x0, x1, y0, y1] = m.extent();
        for a in 0..=57 {
            for b in 0..=43 {
                let x = x0 + (x1 - x0) * f64::from(a) / 57.0;
                let y = y0 + (y1 - y0) * f64::from(b) / 43.0;
                let (w, s) = (m.jet(x, y), t.jet(x, y));
                match (w, s) {
                    (Ok(w), Ok(s)) => assert_eq!(w, s, "at ({x}, {y})"),
                    (Err(w), Err(s)) => assert_eq!(w.to_string(), s.to_string()),
                    (w, s) => panic!("at ({x}, {y}): {w:?} against {s:?}"),
                }
                // σ_h: the tiled map stores the 3 × 3 sums as f32.
                let (sw, st) = (m.height_std(x, y), t.height_std(x, y));
                assert!(sw == st || (sw - st).abs() <= 1e-6 * sw, "{sw} {st}");
            }
        }
        // Across a tile border (x = 8 cells, y = 16 cells): height, gradient
        // and Hessian agree from both sides to rounding.
        let (bx, by) = (m.x0 + 8.0 * m.h, m.y0 + 16.0 * m.h);
        for (xa, ya, xb, yb) in [
            (bx - 1e-9, 1.2, bx + 1e-9, 1.2),
            (2.1, by - 1e-9, 2.1, by + 1e-9),
        ] {
            assert_ne!(t.find(xa, ya).unwrap().0, t.find(xb, yb).unwrap().0);
            let (l, r) = (t.jet(xa, ya).unwrap(), t.jet(xb, yb).unwrap());
            let tol = |v: f64| 1e-6 * (1.0 + v.abs());
            for (u, v) in [
                (l.h, r.h),
                (l.hx, r.hx),
                (l.hy, r.hy),
                (l.hxx, r.hxx),
                (l.hxy, r.hxy),
                (l.hyy, r.hyy),
            ] {
                assert!((u - v).abs() < tol(u), "{l:?}\n{r:?}");
            }
        }
    }

    #[test]
    fn a_damaged_tiled_map_is_refused_naming_the_file_and_byte() {
        let m = bowl_map();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.rtiles");
        m.save_tiled(&p, 16).unwrap();
        let good = std::fs::read(&p).unwrap();
        let q = dir.path().join("bad.rtiles");
        let cases: [(usize, &[u8], &str); 4] = [
            (0, b"NOTATILE", "byte 0: not a rollo tiled map"),
            (56, &3u64.to_le_bytes(), "byte 56: tiles of 3 cells"),
            (32, &f64::NAN.to_le_bytes(), "byte 16: grid origin"),
            (120, &8u64.to_le_bytes(), "byte 120: tile_bytes 8"),
        ];
        for (at, bytes, want) in cases {
            let mut b = good.clone();
            b[at..at + bytes.len()].copy_from_slice(bytes);
            std::fs::write(&q, &b).unwrap();
            let e = TiledMap::open(&q).unwrap_err().to_string();
            assert!(e.starts_with(&format!("{}: {want}", q.display())), "{e}");
        }
        std::fs::write(&q, &good[..good.len() - 4096]).unwrap();
        let e = TiledMap::open(&q).unwrap_err().to_string();
        assert!(e.contains("bytes, a "), "{e}");
        // A non-finite coefficient is found when its tile is loaded.
        let mut b = good.clone();
        let hb = 4096;
        b[hb + 8 * 5..hb + 8 * 6].copy_from_slice(&f64::INFINITY.to_le_bytes());
        std::fs::write(&q, &b).unwrap();
        let t = TiledMap::open(&q).unwrap();
        let e = t.load_tile(0).unwrap_err().to_string();
        assert!(e.contains("tile 0: coefficient 5 is not finite"), "{e}");
        assert!(t.load_tile(1).is_ok());
    }

    #[test]
    fn every_damaged_header_byte_and_truncation_is_an_error_or_a_map_that_answers() {
        let m = bowl_map();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.rtiles");
        m.save_tiled(&p, 16).unwrap();
        let good = std::fs::read(&p).unwrap();
        let q = dir.path().join("bad.rtiles");
        let try_open = |b: &[u8]| {
            std::fs::write(&q, b).unwrap();
            if let Ok(t) = TiledMap::open(&q) {
                let [x0, x1, y0, y1] = t.extent();
                for (x, y) in [
                    (0.5 * (x0 + x1), 0.5 * (y0 + y1)),
                    (x0, y0),
                    (x1, y1),
                    (x1 + 1.0, y0),
                ] {
                    let _ = t.jet(x, y);
                    let _ = t.height_std(x, y);
                }
                for k in 0..t.tiles()[0] * t.tiles()[1] {
                    let _ = t.load_tile(k);
                }
            }
        };
        for at in 0..FIXED_HEADER {
            for flip in [0x01u8, 0x80, 0xff] {
                let mut b = good.clone();
                b[at] ^= flip;
                try_open(&b);
            }
        }
        for len in [0, 7, 64, 127, 4096, 4097, good.len() / 2, good.len() - 1] {
            try_open(&good[..len]);
            assert!(
                TiledMap::open(&q).is_err(),
                "a file cut at {len} bytes was taken"
            );
        }
    }
}
