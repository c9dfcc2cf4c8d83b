//! The tiling of a knot grid (which cells each tile fits, with its
//! margin, and which coefficients it owns) and the point buckets sorted by
//! it, in a scratch file.

use std::io::Write;
use std::path::Path;

use crate::spline::FitError;
use crate::spline::fit::Grid;

/// One tile's stretch of the knot grid: cells [i0, i1) × [j0, j1).
#[derive(Debug, Clone, Copy)]
pub(super) struct Stretch {
    pub i0: usize,
    pub i1: usize,
    pub j0: usize,
    pub j1: usize,
}

/// The tiles of a grid, with their margins.
pub(super) struct Tiling {
    pub grid: Grid,
    pub tile: usize,
    pub margin: usize,
    pub tiles: [usize; 2],
}

impl Tiling {
    pub(super) fn count(&self) -> usize {
        self.tiles[0] * self.tiles[1]
    }

    /// Tile t's cells with its margin, clipped to the grid.
    pub(super) fn extended(&self, t: usize) -> Stretch {
        let (ti, tj) = (t % self.tiles[0], t / self.tiles[0]);
        let (t_, m) = (self.tile, self.margin);
        Stretch {
            i0: (ti * t_).saturating_sub(m),
            i1: ((ti + 1) * t_ + m).min(self.grid.nx),
            j0: (tj * t_).saturating_sub(m),
            j1: ((tj + 1) * t_ + m).min(self.grid.ny),
        }
    }

    /// The coefficients tile t owns along one axis: [k·T, (k+1)·T), the
    /// last tile also up to the grid's n + 3.
    pub(super) fn owned(&self, k: usize, tiles: usize, n: usize) -> std::ops::Range<usize> {
        let a = k * self.tile;
        if k + 1 == tiles {
            a..n + 3
        } else {
            a..a + self.tile
        }
    }

    /// Tile t's own cells and own coefficients in its extended stretch's
    /// local indices, each [i0, i1, j0, j1).
    pub(super) fn own(&self, t: usize) -> [[usize; 4]; 2] {
        let (ti, tj) = (t % self.tiles[0], t / self.tiles[0]);
        let s = self.extended(t);
        let (i0, j0) = (ti * self.tile, tj * self.tile);
        let (i1, j1) = (
            ((ti + 1) * self.tile).min(self.grid.nx),
            ((tj + 1) * self.tile).min(self.grid.ny),
        );
        let ci = self.owned(ti, self.tiles[0], self.grid.nx);
        let cj = self.owned(tj, self.tiles[1], self.grid.ny);
        [
            [i0 - s.i0, i1 - s.i0, j0 - s.j0, j1 - s.j0],
            [
                ci.start - s.i0,
                ci.end - s.i0,
                cj.start - s.j0,
                cj.end - s.j0,
            ],
        ]
    }

    /// Tiles along one axis whose extended stretch holds cell `c`.
    pub(super) fn along(&self, c: usize, tiles: usize) -> std::ops::RangeInclusive<usize> {
        let (t, m) = (self.tile, self.margin);
        // Tile k holds c when k·T − m ≤ c < (k+1)·T + m.
        let lo = (c + 1).saturating_sub(t + m).div_ceil(t).min(tiles - 1);
        let hi = ((c + m) / t).min(tiles - 1);
        lo..=hi
    }
}

/// How the buckets store a point: three u32 offsets from the fit's lower
/// corner (x, y, and the lowest height) in steps of one power of two, the
/// smallest that spans the widest of the three (a 1 km site: 2⁻²² m, so
/// a point moves by at most 0.12 µm). 12 bytes a point where its three f64
/// took 24: 10⁸ points in 16 × 16 tiles bucket 3.5 GB, not 7 GB, which
/// the page cache holds without writing back to disk while it is filled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Codec {
    origin: [f64; 3],
    step: f64,
}

impl Codec {
    /// The codec for points within [lo, hi] (m, per axis).
    pub(super) fn new(lo: [f64; 3], hi: [f64; 3]) -> Self {
        let span = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f64, f64::max);
        let mut step = 2f64.powi(-40);
        if span.is_finite() {
            while step * f64::from(u32::MAX) < span {
                step *= 2.0;
            }
        }
        let origin = std::array::from_fn(|k| if lo[k].is_finite() { lo[k] } else { 0.0 });
        Self { origin, step }
    }

    /// The step (m).
    #[cfg(test)]
    fn step(&self) -> f64 {
        self.step
    }

    #[inline]
    fn encode(&self, p: [f64; 3]) -> [u32; 3] {
        std::array::from_fn(|k| {
            ((p[k] - self.origin[k]) / self.step)
                .round()
                .clamp(0.0, f64::from(u32::MAX)) as u32
        })
    }

    #[inline]
    fn decode(&self, q: [u32; 3]) -> [f64; 3] {
        std::array::from_fn(|k| self.origin[k] + f64::from(q[k]) * self.step)
    }
}

/// Bytes a point takes in a bucket.
const RECORD: usize = 12;

/// Point buckets in a scratch file: each tile's points in chunks.
pub(super) struct Buckets {
    file: std::fs::File,
    codec: Codec,
    pending: Vec<Vec<[u32; 3]>>,
    chunks: Vec<Vec<(u64, usize)>>,
    at: u64,
    chunk: usize,
    /// The bytes of the chunk being written.
    bytes: Vec<u8>,
    pub written: usize,
}

impl Buckets {
    pub(super) fn new(dir: &Path, tiles: usize, codec: Codec) -> Result<Self, FitError> {
        let file = tempfile::tempfile_in(dir)
            .map_err(|e| FitError::Setting(format!("scratch file in {}: {e}", dir.display())))?;
        // 64 MiB of pending points over all tiles, 256 to 64 Ki a chunk.
        let chunk = ((64 << 20) / RECORD / tiles.max(1)).clamp(256, 65_536);
        Ok(Self {
            file,
            codec,
            pending: vec![Vec::new(); tiles],
            chunks: vec![Vec::new(); tiles],
            at: 0,
            chunk,
            bytes: Vec::with_capacity(chunk * RECORD),
            written: 0,
        })
    }

    pub(super) fn push(&mut self, t: usize, p: [f64; 3]) -> std::io::Result<()> {
        self.written += 1;
        let q = self.codec.encode(p);
        let b = &mut self.pending[t];
        if b.capacity() == 0 {
            b.reserve_exact(self.chunk);
        }
        b.push(q);
        if b.len() == self.chunk {
            self.flush(t)?;
        }
        Ok(())
    }

    fn flush(&mut self, t: usize) -> std::io::Result<()> {
        let b = &mut self.pending[t];
        if b.is_empty() {
            return Ok(());
        }
        self.bytes.clear();
        for v in b.iter().flatten() {
            self.bytes.extend_from_slice(&v.to_le_bytes());
        }
        self.file.write_all(&self.bytes)?;
        self.chunks[t].push((self.at, b.len()));
        self.at += self.bytes.len() as u64;
        b.clear();
        Ok(())
    }

    pub(super) fn finish(&mut self) -> std::io::Result<()> {
        for t in 0..self.pending.len() {
            self.flush(t)?;
            self.pending[t] = Vec::new();
        }
        self.file.flush()
    }

    pub(super) fn len(&self, t: usize) -> usize {
        self.chunks[t].iter().map(|c| c.1).sum()
    }

    /// Calls `f` with each of tile t's points, in the order written.
    fn each(&self, t: usize, f: &mut dyn FnMut([f64; 3])) -> std::io::Result<()> {
        use std::os::unix::fs::FileExt;
        let mut buf = Vec::new();
        for &(at, n) in &self.chunks[t] {
            buf.resize(n * RECORD, 0);
            self.file.read_exact_at(&mut buf, at)?;
            for c in buf.chunks_exact(RECORD) {
                let v = |k: usize| u32::from_le_bytes(c[4 * k..4 * k + 4].try_into().expect("4"));
                f(self.codec.decode([v(0), v(1), v(2)]));
            }
        }
        Ok(())
    }

    /// Tile t's points for which `cell` is `Some` (of `cells`), in the
    /// order of their cells: a counting sort over two reads of the bucket
    /// (from the page cache), so that only the sorted points are held.
    pub(super) fn read_by_cell(
        &self,
        t: usize,
        cells: usize,
        cell: impl Fn(&[f64; 3]) -> Option<usize>,
    ) -> std::io::Result<Vec<[f64; 3]>> {
        let mut start = vec![0usize; cells + 1];
        self.each(t, &mut |p| {
            if let Some(c) = cell(&p) {
                start[c + 1] += 1;
            }
        })?;
        for c in 0..cells {
            start[c + 1] += start[c];
        }
        let mut out = vec![[0.0; 3]; start[cells]];
        self.each(t, &mut |p| {
            if let Some(c) = cell(&p) {
                out[start[c]] = p;
                start[c] += 1;
            }
        })?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bucketed_point_moves_by_at_most_half_a_step_of_a_power_of_two() {
        // A 1 km survey in UTM coordinates, heights 300 m apart.
        let lo = [500_000.0, 4_100_000.0, 1200.0];
        let hi = [501_000.0, 4_101_000.0, 1500.0];
        let c = Codec::new(lo, hi);
        assert_eq!(c.step(), 2f64.powi(-22));
        let mut worst = 0.0f64;
        for k in 0..10_000u32 {
            let f = f64::from(k) / 9_999.0;
            let p = [
                lo[0] + 1000.0 * f,
                lo[1] + 1000.0 * (1.0 - f),
                lo[2] + 300.0 * (f * 7.0).fract(),
            ];
            let q = c.decode(c.encode(p));
            for a in 0..3 {
                worst = worst.max((q[a] - p[a]).abs());
            }
        }
        assert!(worst <= 0.5 * c.step() * (1.0 + 1e-6), "{worst:e}");
        // The corners are exact, and a flat site gets the finest step.
        assert_eq!(c.decode(c.encode(lo)), lo);
        assert_eq!(c.decode(c.encode(hi))[0], hi[0]);
        let flat = Codec::new([0.0; 3], [0.0; 3]);
        assert_eq!(flat.decode(flat.encode([0.0; 3])), [0.0; 3]);
    }

    #[test]
    fn a_tile_holds_the_cells_of_its_margin() {
        let tiling = Tiling {
            grid: Grid {
                x0: 0.0,
                y0: 0.0,
                h: 1.0,
                nx: 100,
                ny: 100,
            },
            tile: 10,
            margin: 4,
            tiles: [10, 10],
        };
        for c in 0..100 {
            let want: Vec<usize> = (0..10)
                .filter(|&k| c + 4 >= k * 10 && c < (k + 1) * 10 + 4)
                .collect();
            let got: Vec<usize> = tiling.along(c, 10).collect();
            assert_eq!(got, want, "cell {c}");
        }
        assert_eq!(tiling.owned(9, 10, 100), 90..103);
        assert_eq!(tiling.owned(3, 10, 100), 30..40);
    }
}
