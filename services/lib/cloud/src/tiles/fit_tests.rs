//! The tiled fit against the whole fit, its λ, margins and reports.

use super::*;
use crate::tiles::TiledMap;
use rollo_model::terrain::{AnalyticTerrain, Terrain};

/// The paper's bowl sampled on 6 × 6 m (400 points a m²), noise 2 mm,
/// 1 % outliers of 0.3 m.
fn survey() -> Vec<[f64; 3]> {
    survey_with(0.01)
}

fn survey_with(outlier_fraction: f64) -> Vec<[f64; 3]> {
    let bowl = AnalyticTerrain::paper_bowl();
    crate::sample(
        &bowl,
        &crate::SampleOptions {
            spacing: 0.05,
            extent: [0.0, 6.0, 0.0, 6.0],
            noise_std: 0.002,
            holes: vec![[4.5, 1.5, 0.6]],
            outlier_fraction,
            outlier_offset: 0.3,
            duplicate_fraction: 0.0,
            seed: 7,
        },
    )
    .unwrap()
}

#[test]
fn the_tiled_fit_is_the_whole_fit_to_well_below_the_noise() {
    // Without outliers: with them, a point near the 5 σ̂ limit may be
    // kept by one tile's pilot and dropped by the whole fit's.
    let pts = survey_with(0.0);
    let fit_opts = FitOptions {
        knot_spacing: Some(0.1),
        smoothing: Some(1e-3),
        ..FitOptions::default()
    };
    let (whole, wr) = crate::spline::fit(&pts, &fit_opts).unwrap();
    assert_eq!((whole.nx, whole.ny), (60, 60));
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bowl.rtiles");
    let opts = TiledFitOptions {
        fit: fit_opts,
        tile: 16,
        margin: Some(12),
        ..TiledFitOptions::default()
    };
    let mut src = InMemory {
        points: &pts,
        crs: None,
        name: "survey".into(),
    };
    let (header, r) = fit_tiled(&mut src, &opts, &out).unwrap();
    assert_eq!(r.tiles, [4, 4]);
    assert_eq!((header.nx, header.ny), (60, 60));
    assert_eq!(r.empty_tiles, 0);
    assert_eq!((r.outliers, wr.outliers), (0, 0));
    let tiled = TiledMap::open(&out).unwrap();
    let bowl = AnalyticTerrain::paper_bowl();
    let (mut worst_h, mut worst_g, mut worst_truth) = (0f64, 0f64, 0f64);
    let (mut worst_void, mut worst_void_g) = (0f64, 0f64);
    let mut worst_whole_truth = 0f64;
    for a in 0..=120 {
        for b in 0..=120 {
            let (x, y) = (f64::from(a) * 0.05, f64::from(b) * 0.05);
            match (whole.jet(x, y), tiled.jet(x, y)) {
                (Ok(w), Ok(t)) => {
                    let g = (w.hx - t.hx).abs().max((w.hy - t.hy).abs());
                    if (x - 4.5).hypot(y - 1.5) > 0.9 {
                        worst_h = worst_h.max((w.h - t.h).abs());
                        worst_g = worst_g.max(g);
                    }
                    worst_void = worst_void.max((w.h - t.h).abs());
                    worst_void_g = worst_void_g.max(g);
                    let b = bowl.jet(x, y).unwrap().h;
                    worst_truth = worst_truth.max((t.h - b).abs());
                    worst_whole_truth = worst_whole_truth.max((w.h - b).abs());
                }
                (Err(_), Err(_)) => {}
                (w, t) => panic!("at ({x}, {y}): {w:?} against {t:?}"),
            }
        }
    }
    // Noise 2 mm: the tiled surface is the whole one to 10 µm where
    // there are points; at the rim of the hole, where the surface is
    // the penalty's extrapolation (whose reach is longer), to 0.1 mm.
    assert!(worst_h < 1e-5, "height differs by {worst_h} m");
    assert!(
        worst_void < 1e-4,
        "height differs by {worst_void} m by the hole"
    );
    assert!(worst_g < 1e-4, "slope differs by {worst_g}");
    assert!(
        worst_void_g < 1e-3,
        "slope differs by {worst_void_g} by the hole"
    );
    // And as far from the bowl as the whole fit is.
    assert!(
        worst_truth <= worst_whole_truth + 1e-5,
        "{worst_truth} m from the bowl, the whole fit {worst_whole_truth} m"
    );
}

#[test]
fn an_automatic_tiled_fit_chooses_the_whole_fits_smoothing_on_its_probe_tiles() {
    let pts = survey();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bowl.rtiles");
    let opts = TiledFitOptions {
        fit: FitOptions {
            knot_spacing: Some(0.1),
            ..FitOptions::default()
        },
        tile: 20,
        threads: Some(2),
        ..TiledFitOptions::default()
    };
    let mut src = InMemory {
        points: &pts,
        crs: None,
        name: "survey".into(),
    };
    let (header, r) = fit_tiled(&mut src, &opts, &out).unwrap();
    assert!(r.smoothing > crate::spline::LAMBDA_MIN, "{r:?}");
    // The probes' own cells choose the whole fit's λ (to the
    // bisection's step).
    let (_, wr) = crate::spline::fit(&pts, &opts.fit).unwrap();
    assert!(
        (r.smoothing / wr.smoothing).ln().abs() < 0.4,
        "λ {} tiled against {} whole",
        r.smoothing,
        wr.smoothing
    );
    assert!((r.noise_std - 0.002).abs() < 5e-4, "{r:?}");
    assert_eq!(header.smoothing, r.smoothing);
    let tiled = TiledMap::open(&out).unwrap();
    // The hole answers no data; elsewhere the bowl to a few mm.
    assert!(tiled.jet(4.5, 1.5).is_err());
    let bowl = AnalyticTerrain::paper_bowl();
    for (x, y) in [(1.0, 1.0), (3.0, 3.0), (2.0, 4.0), (5.5, 5.5), (3.99, 2.0)] {
        let (t, b) = (tiled.jet(x, y).unwrap(), bowl.jet(x, y).unwrap());
        assert!((t.h - b.h).abs() < 3e-3, "({x}, {y}): {t:?} {b:?}");
    }
    // A tile size out of range is refused by name.
    let bad = TiledFitOptions {
        tile: 2,
        ..opts.clone()
    };
    let mut src = InMemory {
        points: &pts,
        crs: None,
        name: "survey".into(),
    };
    let e = fit_tiled(&mut src, &bad, &out).unwrap_err().to_string();
    assert!(e.contains("tiles of 2 cells"), "{e}");
}
