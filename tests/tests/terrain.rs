//! System tests of terrain from point clouds: `rollo terrain` from sampling
//! to checking, and both paper scenarios run by the process set on fitted
//! maps.

use std::path::Path;

mod common;
use common::{ok, rollo};
use rollo_runtime::counts::TerrainMapCounts;
use rollo_runtime::results::ServiceResult;

fn rows(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// Samples the scenario's terrain (0.05 m, 2 mm noise), fits a map, and
/// returns its path.
fn fitted_map(scenario: &str, dir: &Path) -> String {
    let cloud = dir.join(format!("{scenario}.pcd"));
    let map = dir.join(format!("{scenario}.rmap"));
    let c = cloud.to_str().unwrap();
    let m = map.to_str().unwrap();
    ok(&rollo(&[
        "terrain",
        "sample",
        "--scenario",
        scenario,
        "--spacing",
        "0.05",
        "--noise",
        "0.002",
        "--format",
        "pcd-binary",
        "--out",
        c,
    ]));
    let fit = ok(&rollo(&["terrain", "fit", c, "--out", m]));
    assert!(fit.contains("noise σ̂"), "{fit}");
    let q = ok(&rollo(&["terrain", "query", m, "0.1", "-0.2"]));
    assert!(q.contains("h_xy"), "{q}");
    m.to_string()
}

/// The process set on a map fitted to a noisy sampled cloud follows the
/// run on the analytic terrain: with ideal sensors, so the terrain is the
/// only difference, the contact paths stay within 5 mm of each other (2 %
/// of the radius) over the whole run, for both paper scenarios.
#[test]
fn both_paper_scenarios_run_on_fitted_maps_close_to_the_analytic_runs() {
    let dir = tempfile::tempdir().unwrap();
    for scenario in ["paper-angular-velocity", "paper-trajectory"] {
        let map = fitted_map(scenario, dir.path());
        let json = ok(&rollo(&[
            "terrain",
            "check",
            &map,
            "--scenario",
            scenario,
            "--json",
        ]));
        let c: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert_eq!(c["no_data"], 0, "{c}");
        assert!(c["height_m"]["rms"].as_f64().unwrap() < 2e-3, "{c}");
        let mut paths = Vec::new();
        for (tag, extra) in [("analytic", None), ("map", Some(map.as_str()))] {
            let out = dir.path().join(format!("{scenario}-{tag}"));
            let p = format!("tt{}{}{tag}", std::process::id(), &scenario[6..9]);
            let mut args = vec![
                "up",
                "--lockstep",
                "--ideal-sensors",
                "--scenario",
                scenario,
                "--prefix",
                &p,
                "--out",
                out.to_str().unwrap(),
            ];
            if let Some(m) = extra {
                args.extend(["--terrain-map", m]);
            }
            ok(&rollo(&args));
            paths.push(rows(&out.join("trajectory.csv")));
        }
        assert_eq!(paths[0].len(), paths[1].len());
        let worst = paths[0]
            .iter()
            .zip(&paths[1])
            .map(|(a, b)| (1..4).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        assert!(
            worst < 5e-3,
            "{scenario}: contact paths differ by {worst} m"
        );
    }
}

/// Bad input: a malformed cloud names the file and line; a map that is not
/// one names the file and byte; `rollo up` on a missing map says which key.
#[test]
fn bad_clouds_and_maps_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.xyz");
    std::fs::write(&bad, "0 0 0\n1 1 1\n2 two 2\n").unwrap();
    let o = rollo(&[
        "terrain",
        "fit",
        bad.to_str().unwrap(),
        "--out",
        dir.path().join("x.rmap").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.xyz: line 3: `two` is not a number"),
        "{err}"
    );
    let not_map = dir.path().join("not.rmap");
    std::fs::write(&not_map, b"hello").unwrap();
    let o = rollo(&["terrain", "query", not_map.to_str().unwrap(), "0", "0"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("not.rmap: byte"),
        "{err}"
    );
    let o = rollo(&[
        "up",
        "--lockstep",
        "--duration",
        "0.1",
        "--prefix",
        &format!("tt{}missing", std::process::id()),
        "--terrain-map",
        dir.path().join("missing.rmap").to_str().unwrap(),
        "--out",
        dir.path().join("up").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("missing.rmap"), "{err}");
}

/// The paper's circle on a map fitted from a LAZ survey of the paper's bowl
/// in UTM-like coordinates (x + 500 000 m, y + 4 100 000 m, z + 1000 m,
/// EPSG:32611; 2 mm noise, 1 % outliers in the ground class, 10 % points of
/// vegetation above the ground): the map keeps the survey's CRS and its own
/// local origin, the deployment puts the inertial frame at the survey
/// coordinates of the bowl's origin, and the set tracks the circle as on
/// the analytic bowl: the contact paths and the tracking errors within
/// 5 mm over the whole run.
#[test]
fn the_paper_circle_on_a_map_fitted_from_a_laz_survey_in_utm_coordinates() {
    let dir = tempfile::tempdir().unwrap();
    let laz = dir.path().join("site.laz");
    let map = dir.path().join("site.rmap");
    let shift = [500_000.0, 4_100_000.0, 1000.0];
    ok(&rollo(&[
        "terrain",
        "sample",
        "--scenario",
        "paper-trajectory",
        "--spacing",
        "0.05",
        "--noise",
        "0.002",
        "--outliers",
        "0.01",
        "--non-ground",
        "0.1",
        "--shift=500000,4100000,1000",
        "--epsg",
        "32611",
        "--format",
        "laz",
        "--out",
        laz.to_str().unwrap(),
    ]));
    let fit = ok(&rollo(&[
        "terrain",
        "fit",
        laz.to_str().unwrap(),
        "--out",
        map.to_str().unwrap(),
    ]));
    // The vegetation was left out by class, the outliers by the fit; the
    // map's frame: the survey's CRS, a local origin at the survey's corner.
    assert!(fit.contains("of another class"), "{fit}");
    let m = rollo_cloud::spline::SplineMap::load(&map).unwrap();
    assert_eq!(m.crs.as_deref(), Some("EPSG:32611"), "{fit}");
    assert!(
        m.origin[0] > 499_990.0 && m.origin[0] < 500_000.0 && m.origin[2] == 0.0,
        "{:?}",
        m.origin
    );
    assert!(fit.contains("frame local: origin x 4999"), "{fit}");
    // A query in the survey's coordinates and in the local frame: one jet.
    let [ox, oy, _] = m.origin;
    let q_src = ok(&rollo(&[
        "terrain",
        "query",
        map.to_str().unwrap(),
        "500003",
        "4100006",
        "--source-coordinates",
    ]));
    let (lx, ly) = (
        format!("{}", 500_003.0 - ox),
        format!("{}", 4_100_006.0 - oy),
    );
    let q_local = ok(&rollo(&[
        "terrain",
        "query",
        map.to_str().unwrap(),
        &lx,
        &ly,
    ]));
    assert!(q_src.contains("EPSG:32611"), "{q_src}");
    let h = |q: &str| {
        q.lines()
            .find_map(|l| l.strip_prefix("h "))
            .and_then(|l| l.split_whitespace().next())
            .unwrap()
            .parse::<f64>()
            .unwrap()
    };
    assert_eq!(h(&q_src), h(&q_local), "{q_src}\n{q_local}");
    let bowl = rollo_model::terrain::AnalyticTerrain::paper_bowl();
    let truth = rollo_model::terrain::Terrain::jet(&bowl, 3.0, 6.0)
        .unwrap()
        .h
        + shift[2];
    assert!(
        (h(&q_src) - truth).abs() < 5e-3,
        "{q_src}: the bowl is at {truth} m"
    );

    // The same survey as a tiled map of 1.6 m tiles on the same knots, so
    // the circle crosses tile borders and tiles come and go around it.
    let tiled = dir.path().join("site.rtiles");
    let fit_t = ok(&rollo(&[
        "terrain",
        "fit",
        laz.to_str().unwrap(),
        "--out",
        tiled.to_str().unwrap(),
        "--tile",
        "16",
        "--knot-spacing",
        &m.h.to_string(),
    ]));
    assert!(
        fit_t.contains("EPSG:32611") && fit_t.contains("tiles of 16"),
        "{fit_t}"
    );

    let mut paths = Vec::new();
    let origin = format!(
        "terrain_map.inertial_origin=[{:.1}, {:.1}, {:.1}]",
        shift[0], shift[1], shift[2]
    );
    for tag in ["analytic", "survey", "tiled"] {
        let out = dir.path().join(tag);
        let p = format!("tls{}{tag}", std::process::id());
        let mut args = vec![
            "up",
            "--lockstep",
            "--ideal-sensors",
            "--scenario",
            "paper-trajectory",
            "--prefix",
            &p,
            "--out",
            out.to_str().unwrap(),
        ];
        if tag == "survey" {
            args.extend(["--terrain-map", map.to_str().unwrap(), "--set", &origin]);
        }
        if tag == "tiled" {
            args.extend([
                "--terrain-map",
                tiled.to_str().unwrap(),
                "--set",
                &origin,
                "--set",
                "terrain_map.tile_radius=1",
            ]);
        }
        ok(&rollo(&args));
        if tag == "tiled" {
            let c: TerrainMapCounts = ServiceResult::read_counts(&out).unwrap();
            assert_eq!(c.invalid_queries, 0, "{c:?}");
            assert_eq!(c.tiles_bad, Some(0), "{c:?}");
            // Around the circle: brought in and let go, never more than the
            // 3 × 3 square at once.
            assert!(c.tiles_released.unwrap() > 0, "{c:?}");
            assert!(c.tiles_loaded.unwrap() > 9, "{c:?}");
            assert!(c.tiles_resident_max.unwrap() <= 9, "{c:?}");
        }
        if tag == "survey" {
            let tm: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(out.join("terrain-map.json")).unwrap(),
            )
            .unwrap();
            let notes = tm["notes"].to_string();
            assert!(notes.contains("EPSG:32611"), "{notes}");
            let c: TerrainMapCounts = ServiceResult::read_counts(&out).unwrap();
            assert_eq!(c.invalid_queries, 0, "{tm}");
        }
        paths.push(rows(&out.join("trajectory.csv")));
    }
    assert_eq!(paths[0].len(), paths[1].len());
    assert_eq!(paths[0].len(), paths[2].len());
    // Contact point (x_c, y_c, z_c: columns 1-3) and tracking error
    // (e_1, e_2: columns 15-16).
    let differ = |a: usize, b: usize, cols: &[usize]| {
        paths[a]
            .iter()
            .zip(&paths[b])
            .map(|(a, b)| {
                cols.iter()
                    .map(|&i| (a[i] - b[i]).abs())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max)
    };
    let (path_d, error_d) = (differ(0, 1, &[1, 2, 3]), differ(0, 1, &[15, 16]));
    assert!(path_d < 5e-3, "contact paths differ by {path_d} m");
    assert!(error_d < 5e-3, "tracking errors differ by {error_d} m");
    eprintln!("survey map vs analytic: paths {path_d:.2e} m, tracking errors {error_d:.2e} m");
    let (path_t, error_t) = (differ(0, 2, &[1, 2, 3]), differ(0, 2, &[15, 16]));
    assert!(path_t < 5e-3, "tiled: contact paths differ by {path_t} m");
    assert!(
        error_t < 5e-3,
        "tiled: tracking errors differ by {error_t} m"
    );
    let (path_w, error_w) = (differ(1, 2, &[1, 2, 3]), differ(1, 2, &[15, 16]));
    eprintln!(
        "tiled map vs analytic: paths {path_t:.2e} m, tracking errors {error_t:.2e} m; vs the whole map {path_w:.2e} m, {error_w:.2e} m"
    );
}
