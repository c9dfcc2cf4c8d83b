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
mod header;
mod near;
mod reader;
mod tiling;
mod writer;

use header::PAGE;
pub use header::{DEFAULT_TILE, MAGIC, MAX_TILE, TiledHeader};
pub use near::NearTiles;
pub use reader::{Residence, TiledMap};
pub use writer::write;

pub use fit::{
    DEFAULT_MARGIN, MAX_AUTO_MARGIN, PROBE_POINTS, TiledFitOptions, TiledFitReport, fit_tiled,
    margin_for,
};

#[cfg(target_endian = "big")]
compile_error!("tiled maps are read in place as little-endian numbers");

#[cfg(test)]
mod tests {
    use super::header::FIXED_HEADER;
    use super::*;
    use crate::spline::SplineMap;
    use rollo_model::terrain::Terrain;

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
