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

/// Point buckets in a scratch file: each tile's points in chunks.
pub(super) struct Buckets {
    file: std::fs::File,
    pending: Vec<Vec<[f64; 3]>>,
    chunks: Vec<Vec<(u64, usize)>>,
    at: u64,
    chunk: usize,
    /// The bytes of the chunk being written.
    bytes: Vec<u8>,
    pub written: usize,
}

impl Buckets {
    pub(super) fn new(dir: &Path, tiles: usize) -> Result<Self, FitError> {
        let file = tempfile::tempfile_in(dir)
            .map_err(|e| FitError::Setting(format!("scratch file in {}: {e}", dir.display())))?;
        // 64 MiB of pending points over all tiles, 256 to 64 Ki a chunk.
        let chunk = ((64 << 20) / 24 / tiles.max(1)).clamp(256, 65_536);
        Ok(Self {
            file,
            pending: vec![Vec::new(); tiles],
            chunks: vec![Vec::new(); tiles],
            at: 0,
            chunk,
            bytes: Vec::with_capacity(chunk * 24),
            written: 0,
        })
    }

    pub(super) fn push(&mut self, t: usize, p: [f64; 3]) -> std::io::Result<()> {
        self.written += 1;
        let b = &mut self.pending[t];
        if b.capacity() == 0 {
            b.reserve_exact(self.chunk);
        }
        b.push(p);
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
            buf.resize(n * 24, 0);
            self.file.read_exact_at(&mut buf, at)?;
            for c in buf.chunks_exact(24) {
                let v = |k: usize| f64::from_le_bytes(c[8 * k..8 * k + 8].try_into().expect("8"));
                f([v(0), v(1), v(2)]);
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
