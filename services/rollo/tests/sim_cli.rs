//! `rollo sim` end to end: the real binary, its files, and its errors.

use std::path::Path;
use std::process::Command;

use rollo_model::terrain::{AnalyticTerrain, Terrain};

fn rollo(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rollo"))
        .args(args)
        .output()
        .expect("run rollo")
}

fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect())
        .collect();
    (header, rows)
}

const REQUIRED: [&str; 18] = [
    "t", "x_c", "y_c", "z_c", "p_x", "p_y", "p_z", "w_x", "w_y", "w_z", "psi", "tau_1", "tau_2",
    "tau_3", "lambda_n", "e_1", "e_2", "e_3",
];

#[test]
fn sim_writes_the_files_with_the_contract_columns() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x");
    let o = rollo(&[
        "sim",
        "--scenario",
        "paper-trajectory",
        "--duration",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("min normal force") && stdout.contains("settle time"),
        "{stdout}"
    );
    for f in [
        "trajectory.csv",
        "summary.json",
        "terrain.svg",
        "errors.svg",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    for f in ["terrain.svg", "errors.svg"] {
        let svg = std::fs::read_to_string(out.join(f)).unwrap();
        assert!(
            svg.contains("<svg") && svg.contains("</svg>") && svg.len() > 10_000,
            "{f}"
        );
    }
    let (header, rows) = read_csv(&out.join("trajectory.csv"));
    assert_eq!(&header[..18], &REQUIRED[..]);
    assert_eq!(rows.len(), 201, "one row every 0.01 s from 0 to 2 s");
    let bowl = AnalyticTerrain::paper_bowl();
    for (i, r) in rows.iter().enumerate() {
        assert!(
            (r[0] - i as f64 * 0.01).abs() < 1e-12,
            "row {i} at t = {}",
            r[0]
        );
        // The contact point is on the terrain and the centre R above it.
        let j = bowl.jet(r[1], r[2]).unwrap();
        assert!((r[3] - j.h).abs() < 1e-12, "row {i}: z_c off the terrain");
        let d = ((r[4] - r[1]).powi(2) + (r[5] - r[2]).powi(2) + (r[6] - r[3]).powi(2)).sqrt();
        assert!((d - 0.25).abs() < 1e-12, "row {i}: |p − c| = {d}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "final_error",
        "peak_error",
        "settle_time_s",
        "peak_generalized_force",
        "min_normal_force_n",
        "error_at_1_5_s",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    let final_e = rows
        .last()
        .map(|r| (r[15].powi(2) + r[16].powi(2) + r[17].powi(2)).sqrt())
        .unwrap();
    assert!((summary["final_error"].as_f64().unwrap() - final_e).abs() < 1e-12);
}

#[test]
fn sampled_angular_velocity_run_decays_at_the_gain() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path();
    let o = rollo(&[
        "sim",
        "--scenario",
        "paper-angular-velocity",
        "--control-rate",
        "1000",
        "--duration",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (_, rows) = read_csv(&out.join("trajectory.csv"));
    let e0 = [-2.5f64, -4.0, -6.0];
    let size = e0.iter().map(|v| v * v).sum::<f64>().sqrt();
    for r in rows.iter().step_by(10) {
        for k in 0..3 {
            let analytic = e0[k] * (-10.0 * r[0]).exp();
            // 1e-2 of the initial size: MODEL.md property 4 for a 1 kHz hold.
            assert!(
                (r[15 + k] - analytic).abs() < 1e-2 * size,
                "t = {}: e_{k} = {}",
                r[0],
                r[15 + k]
            );
        }
    }
}

#[test]
fn bad_arguments_are_refused_with_the_key_named() {
    let o = rollo(&["sim", "--scenario", "paper-nothing"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("paper-nothing"));
    let o = rollo(&["sim", "--param", "gains.kv=3", "--print-params"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("gains"), "{err}");
    let o = rollo(&["sim", "--param", "radius=0", "--duration", "0.1"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("`radius`"));
    let o = rollo(&["sim", "--param", "kv=[1,1,1]", "--print-params"]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("kv = [1.0, 1.0, 1.0]"));
}

#[test]
fn the_crater_bottom_is_refused_with_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let o = rollo(&[
        "sim",
        "--scenario",
        "paper-angular-velocity",
        "--param",
        "x0=0.0",
        "--param",
        "y0=0.0",
        "--duration",
        "0.1",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("too concave") && err.contains("(0.0000, 0.0000)"),
        "{err}"
    );
    assert!(!err.contains("NaN"));
}

/// The summary says each thing once and with its unit: lift-off only in the
/// contact line, τ's unit by the law's coordinates, and a run that starts
/// on its reference has nothing to settle (not "never").
#[test]
fn the_summary_gives_units_and_one_count_per_thing() {
    let dir = tempfile::tempdir().unwrap();
    let out = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let av = rollo(&[
        "sim",
        "--scenario",
        "paper-angular-velocity",
        "--duration",
        "1",
        "--out",
        &out("a"),
    ]);
    let text = String::from_utf8_lossy(&av.stdout);
    assert!(av.status.success(), "{text}");
    let tau = text.lines().find(|l| l.contains("peak |tau|")).unwrap();
    assert!(tau.ends_with("[N·m]"), "{tau}");
    assert_eq!(text.matches("lift-off").count(), 1, "{text}");
    assert!(!text.contains("off the ground"), "{text}");
    // On the paper's circle from its start point at its speed: e(0) = 0.
    let on = rollo(&[
        "sim",
        "--scenario",
        "paper-trajectory",
        "--duration",
        "1",
        "--param",
        "x0=5.0",
        "--param",
        "y0=0.0",
        "--param",
        "contact_velocity0=[0.0,5.0]",
        "--out",
        &out("t"),
    ]);
    let text = String::from_utf8_lossy(&on.stdout);
    assert!(on.status.success(), "{text}");
    assert!(text.contains("initial 0.000000"), "{text}");
    let settle = text.lines().find(|l| l.contains("settle time")).unwrap();
    assert!(
        settle.contains("no initial error") && !settle.contains("never"),
        "{settle}"
    );
    let tau = text.lines().find(|l| l.contains("peak |tau|")).unwrap();
    assert!(tau.contains("(N)") && tau.contains("(N·m)"), "{tau}");
}
