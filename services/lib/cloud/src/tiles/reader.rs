//! Reading a tiled map through a memory mapping, tile by tile.

use std::path::{Path, PathBuf};

use rollo_model::terrain::{Jet, Terrain, TerrainError};

use crate::spline::{MapFileError, local_height_std, locate, patch_jet};

use super::*;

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
    pub(super) fn find(&self, x: f64, y: f64) -> Option<(usize, usize, usize, f64, f64)> {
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
