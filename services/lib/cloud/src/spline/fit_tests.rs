//! Unit tests of the smoothing-spline fit: a far survey fitted in its local frame, the histogram median.

use super::*;
use crate::survey::InMemory;
use rollo_model::terrain::{AnalyticTerrain, Terrain};

fn bowl_points(shift: [f64; 3]) -> Vec<[f64; 3]> {
    let bowl = AnalyticTerrain::paper_bowl();
    let mut g = rollo_model::noise::Gaussian::new(3, 0.002);
    let mut pts = Vec::new();
    for i in 0..60 {
        for j in 0..60 {
            let (x, y) = (f64::from(i) * 0.05, f64::from(j) * 0.05);
            let z = bowl.jet(x, y).unwrap().h + g.sample();
            pts.push([x + shift[0], y + shift[1], z + shift[2]]);
        }
    }
    pts
}

#[test]
fn a_survey_far_from_zero_is_fitted_in_its_local_frame_as_if_it_were_at_zero() {
    let (near, _) = fit(&bowl_points([0.0; 3]), &FitOptions::default()).unwrap();
    let shift = [500_000.0, 4_100_000.0, 1000.0];
    let pts = bowl_points(shift);
    let mut src = InMemory {
        points: &pts,
        crs: Some("EPSG:32611".into()),
        name: "survey".into(),
    };
    let opts = FitOptions {
        origin: Some(shift),
        ..FitOptions::default()
    };
    let (far, r) = fit_stream(&mut src, &opts).unwrap();
    assert_eq!(far.origin, shift);
    assert_eq!(far.crs.as_deref(), Some("EPSG:32611"));
    assert_eq!(r.outliers, 0);
    assert_eq!(
        (near.nx, near.ny, near.smoothing),
        (far.nx, far.ny, far.smoothing)
    );
    let bowl = AnalyticTerrain::paper_bowl();
    for (x, y) in [(0.5, 0.5), (1.3, 2.2), (2.9, 0.1)] {
        let (a, b) = (near.jet(x, y).unwrap(), far.jet(x, y).unwrap());
        // The same fit but for the rounding of the shifted input (6e-11 m).
        assert!((a.h - b.h).abs() < 1e-8, "{a:?} {b:?}");
        assert!((a.hx - b.hx).abs() < 1e-7 && (a.hxy - b.hxy).abs() < 1e-6);
        let t = bowl.jet(x, y).unwrap();
        assert!(
            (b.h - t.h).abs() < 3e-3 && (b.hx - t.hx).abs() < 2e-2,
            "{b:?} {t:?}"
        );
    }
    // Without an origin given: the lower corner to the metre, height 0.
    let mut src = InMemory {
        points: &pts,
        crs: None,
        name: "survey".into(),
    };
    let (auto, _) = fit_stream(&mut src, &FitOptions::default()).unwrap();
    assert_eq!(auto.origin, [500_000.0, 4_100_000.0, 0.0]);
    let j = auto.jet(1.3, 2.2).unwrap();
    assert!((j.h - 1000.0 - near.jet(1.3, 2.2).unwrap().h).abs() < 1e-6);
}

#[test]
fn the_histogram_median_is_within_its_bin() {
    let mut h = AbsHistogram::new();
    for k in 1..=1001 {
        h.add(f64::from(k) * 1e-4 * if k % 2 == 0 { 1.0 } else { -1.0 });
    }
    let m = h.median();
    assert!((m / 0.0501 - 1.0).abs() < 0.001, "{m}");
    let mut z = AbsHistogram::new();
    z.add(0.0);
    assert_eq!(z.median(), 0.0);
    // Any one value from 10 nm to 500 m is its own median to 0.1 %.
    let mut v = 1e-8;
    while v < 500.0 {
        let mut h = AbsHistogram::new();
        h.add(-v);
        let m = h.median();
        assert!((m / v - 1.0).abs() < 1e-3, "{v}: {m}");
        v *= 1.37;
    }
}
