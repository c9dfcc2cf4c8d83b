//! A map file of either kind: a whole map (`.rmap`, read into memory) or a
//! tiled one (`.rtiles`, memory-mapped), told apart by its first 8 bytes.

use std::io::Read;
use std::path::Path;

use rollo_model::terrain::{Jet, Terrain, TerrainError};

use crate::spline::{MapFileError, SplineMap};
use crate::tiles::{MAGIC as TILED_MAGIC, TiledMap};

/// A fitted map, whole or tiled.
#[derive(Debug)]
pub enum Map {
    /// A whole map in memory.
    Whole(SplineMap),
    /// A tiled map, memory-mapped.
    Tiled(TiledMap),
}

impl Map {
    /// Opens a map file of either kind (by its magic).
    pub fn open(path: &Path) -> Result<Self, MapFileError> {
        if is_tiled(path)? {
            Ok(Self::Tiled(TiledMap::open(path)?))
        } else {
            Ok(Self::Whole(SplineMap::load(path)?))
        }
    }

    /// Where the map's local frame has its origin, in the source's
    /// coordinates (m).
    pub fn origin(&self) -> [f64; 3] {
        match self {
            Self::Whole(m) => m.origin,
            Self::Tiled(m) => m.header.origin,
        }
    }

    /// The frame the map serves, in words.
    pub fn frame(&self) -> String {
        match self {
            Self::Whole(m) => m.frame(),
            Self::Tiled(m) => m.frame(),
        }
    }

    /// The extent [x_min, x_max, y_min, y_max] (m, local).
    pub fn extent(&self) -> [f64; 4] {
        match self {
            Self::Whole(m) => m.extent(),
            Self::Tiled(m) => m.extent(),
        }
    }

    /// Knot spacing (m), relative smoothing λ and noise estimate σ̂ (m).
    pub fn fit_settings(&self) -> (f64, f64, f64) {
        match self {
            Self::Whole(m) => (m.h, m.smoothing, m.noise_std),
            Self::Tiled(m) => (m.header.h, m.header.smoothing, m.header.noise_std),
        }
    }
}

/// Whether the file at `path` is a tiled map (its first 8 bytes).
pub fn is_tiled(path: &Path) -> Result<bool, MapFileError> {
    let mut magic = [0u8; 8];
    let mut f = std::fs::File::open(path).map_err(|cause| MapFileError::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    let n = f.read(&mut magic).map_err(|cause| MapFileError::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    Ok(n == 8 && &magic == TILED_MAGIC)
}

impl Terrain for Map {
    fn jet(&self, x: f64, y: f64) -> Result<Jet, TerrainError> {
        match self {
            Self::Whole(m) => m.jet(x, y),
            Self::Tiled(m) => m.jet(x, y),
        }
    }

    fn height_std(&self, x: f64, y: f64) -> f64 {
        match self {
            Self::Whole(m) => m.height_std(x, y),
            Self::Tiled(m) => m.height_std(x, y),
        }
    }
}
