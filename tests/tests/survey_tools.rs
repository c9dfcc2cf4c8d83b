//! The survey formats against the tools surveys come from, installed from
//! PyPI on first use: laspy with lazrs (LAS/LAZ) and GDAL through rasterio
//! (GeoTIFF) write the fixtures afresh (`make.py`), and rollo reads what
//! they say they wrote; laspy reads the LAZ rollo writes.

use std::path::Path;

mod common;

const TOOLS: &[(&str, &str)] = &[
    ("laspy[lazrs]>=2.5,<3", "laspy"),
    ("lazrs>=0.6,<0.9", "lazrs"),
    ("rasterio>=1.3,<2", "rasterio"),
    ("numpy>=1.24", "numpy"),
];

#[test]
fn files_from_laspy_lazrs_and_gdal_read_as_those_tools_describe_them() {
    let Some(py) = common::python::with_packages(TOOLS) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../services/lib/cloud/tests/data/survey/make.py");
    let o = py.command().arg(&script).arg(dir.path()).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("manifest.json")).unwrap())
            .unwrap();
    let mut files = 0;
    for (name, want) in m.as_object().unwrap() {
        files += 1;
        let c = rollo_cloud::read::read_cloud(&dir.path().join(name))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let sum: f64 = c.points.iter().map(|p| p[2]).sum();
        if let Some(valid) = want.get("valid") {
            // GeoTIFF: the valid pixels, their sum in metres.
            assert_eq!(c.points.len() as u64, valid.as_u64().unwrap(), "{name}");
            let s = want["sum_z"].as_f64().unwrap() * want["z_scale"].as_f64().unwrap();
            assert!((sum - s).abs() < 1e-6 * s.abs(), "{name}: {sum} vs {s}");
        } else {
            // LAS/LAZ: the ground when classified, every point when not.
            let ground = want["ground"].as_u64().unwrap();
            let n = if ground > 0 {
                ground
            } else {
                want["points"].as_u64().unwrap()
            };
            assert_eq!(c.points.len() as u64, n, "{name}");
            let s = want["sum_z_ground"].as_f64().unwrap();
            assert!((sum - s).abs() < 1e-6, "{name}: {sum} vs {s}");
        }
        assert_eq!(
            c.crs.is_some(),
            want["crs"].is_string(),
            "{name}: {:?}",
            c.crs
        );
    }
    assert_eq!(files, 6);

    // The other way: laspy (lazrs) reads the LAZ that `rollo terrain sample`
    // writes, with its CRS keys and classes.
    let laz = dir.path().join("rollo.laz");
    common::ok(&common::rollo(&[
        "terrain",
        "sample",
        "--scenario",
        "paper-trajectory",
        "--spacing",
        "0.2",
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
    let ours = rollo_cloud::survey::read(
        &laz,
        &rollo_cloud::survey::SurveyOptions {
            classes: Some(vec![2, 5]),
        },
    )
    .unwrap();
    let code = "import json, sys, laspy, numpy as np\n\
                f = laspy.read(sys.argv[1])\n\
                print(json.dumps({'n': len(f.points), 'sum_z': float(np.sum(f.z)),\n\
                  'min_x': float(np.min(f.x)), 'classes': sorted(set(int(c) for c in f.classification)),\n\
                  'epsg': [k.value_offset for k in f.header.vlrs[0].geo_keys if k.id == 3072]}))\n";
    let o = py.command().args(["-c", code]).arg(&laz).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["n"].as_u64().unwrap() as usize, ours.points.len(), "{r}");
    let sum: f64 = ours.points.iter().map(|p| p[2]).sum();
    assert!((r["sum_z"].as_f64().unwrap() - sum).abs() < 1e-6, "{r}");
    assert!(r["min_x"].as_f64().unwrap() > 499_990.0, "{r}");
    assert_eq!(r["classes"], serde_json::json!([2, 5]), "{r}");
    assert_eq!(r["epsg"], serde_json::json!([32611]), "{r}");
}
