//! System tests of terrain from point clouds: `rollo terrain` from sampling
//! to checking, and both paper scenarios run by the process set on fitted
//! maps.

use std::path::Path;

mod common;
use common::{ok, rollo};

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
