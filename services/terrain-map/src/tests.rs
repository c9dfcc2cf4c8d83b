//! Unit tests of the terrain-map server's answers.

use super::*;
use rollo_model::terrain::{Bounded, Domain};

fn q(x: f64, y: f64) -> TerrainQuery {
    TerrainQuery {
        header: Header::new(5, 0, 42),
        x,
        y,
        radius: 0.25,
    }
}

#[test]
fn answers_carry_the_jet_and_the_right_status() {
    let crater = AnalyticTerrain::paper_crater();
    let a = answer(&crater, &q(-0.5, -0.5), 0.05, 1);
    assert_eq!(a.status, terrain_status::OK);
    assert_eq!(a.jet, crater.jet(-0.5, -0.5).unwrap().to_array());
    assert_eq!((a.query_sequence, a.header.origin_ns), (5, 42));
    assert_eq!(
        answer(&crater, &q(0.0, 0.0), 0.05, 2).status,
        terrain_status::TOO_CONCAVE
    );
    assert_eq!(
        answer(&crater, &q(f64::NAN, 0.0), 0.05, 3).status,
        terrain_status::INVALID_QUERY
    );
    let bounded = Bounded {
        terrain: crater,
        domain: Domain {
            x_min: -1.0,
            x_max: 1.0,
            y_min: -1.0,
            y_max: 1.0,
        },
    };
    assert_eq!(
        answer(&bounded, &q(2.0, 0.0), 0.05, 4).status,
        terrain_status::OUTSIDE_MAP
    );
}

#[test]
fn a_map_is_served_in_the_inertial_frame_the_deployment_places() {
    // A plane map at 1012 m in survey coordinates, its local origin at
    // (500 000, 4 100 000, 0); the inertial frame at (500 010,
    // 4 100 020, 1000).
    let pts: Vec<[f64; 3]> = (0..900)
        .map(|k| {
            [
                500_000.0 + f64::from(k % 30),
                4_100_000.0 + f64::from(k / 30),
                1012.0,
            ]
        })
        .collect();
    let mut src = rollo_cloud::survey::InMemory {
        points: &pts,
        crs: Some("EPSG:32611".into()),
        name: "plane".into(),
    };
    let (map, _) = rollo_cloud::spline::fit_stream(&mut src, &Default::default()).unwrap();
    assert_eq!(map.origin, [500_000.0, 4_100_000.0, 0.0]);
    let served = Served::Map(Arc::new(in_inertial_frame(
        Map::Whole(map),
        Some([500_010.0, 4_100_020.0, 1000.0]),
    )));
    assert_eq!(served.frame_origin(), [500_010.0, 4_100_020.0, 1000.0]);
    assert!(served.frame().contains("EPSG:32611"), "{}", served.frame());
    // The inertial origin is 12 m under the plane, 10 m and 20 m into it.
    let j = served.jet(0.0, 0.0).unwrap();
    assert!((j.h - 12.0).abs() < 1e-6, "{j:?}");
    assert!(
        served.jet(-11.0, 0.0).is_err(),
        "outside: x < 500 000 in the survey"
    );
    let a = AnalyticTerrain::paper_crater();
    assert_eq!(Served::Analytic(a).frame_origin(), [0.0; 3]);
}

#[test]
fn a_tiled_map_is_served_as_the_whole_map_with_its_tiles_brought_in_around_the_robot() {
    let pts: Vec<[f64; 3]> = (0..100 * 100)
        .map(|k| {
            let (x, y) = (f64::from(k % 100) * 0.1, f64::from(k / 100) * 0.1);
            [x, y, 0.05 * x * x - 0.03 * x * y + 0.1 * y]
        })
        .collect();
    let opts = rollo_cloud::spline::FitOptions {
        knot_spacing: Some(0.2),
        ..Default::default()
    };
    let (whole, _) = rollo_cloud::spline::fit(&pts, &opts).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("plane.rtiles");
    whole.save_tiled(&path, 8).unwrap();
    let tiled = Served::Map(Arc::new(in_inertial_frame(Map::open(&path).unwrap(), None)));
    let whole = Served::Map(Arc::new(in_inertial_frame(Map::Whole(whole), None)));
    let mut p = Prefetch::start(&tiled, 1).expect("a tiled map");
    assert!(Prefetch::start(&whole, 1).is_none());
    // Tile (3, 3) of 7 × 7 holds (5, 5): its 3 × 3 square comes in.
    p.near(5.0, 5.0);
    let c = p.stop();
    assert_eq!((c.loaded, c.released, c.bad, c.resident_max), (9, 0, 0, 9));
    let q = |x: f64, y: f64| TerrainQuery {
        header: Header::new(1, 0, 0),
        x,
        y,
        radius: 0.2,
    };
    for (x, y) in [(5.0, 5.0), (1.55, 8.3), (9.8, 0.1), (3.2, 3.2), (11.0, 1.0)] {
        let (a, b) = (
            answer(&whole, &q(x, y), 0.0, 1),
            answer(&tiled, &q(x, y), 0.0, 1),
        );
        assert_eq!((a.status, a.jet), (b.status, b.jet), "at ({x}, {y})");
    }
}
