//! Writing a tiled map whole, under a temporary name, then renamed.

use std::path::Path;

use crate::spline::{MapFileError, SplineMap};

use super::*;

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
