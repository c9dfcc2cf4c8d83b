//! The fuzz targets' bodies (`fuzz/fuzz_targets/`) on every seed of their
//! corpus (`fuzz/corpus/TARGET/seed-*`) and every input a fuzzing run
//! found failing (`fuzz/regressions/TARGET/`, kept after the fix): the
//! parsers and checks must give an error or a value, never a panic, with
//! the targets' invariants — in CI, without libFuzzer.

use std::path::{Path, PathBuf};

use rollo_model::simulation::Scenario;
use rollo_model::terrain::Terrain;
use rollo_runtime::config::Deployment;
use rollo_runtime::scenario::ScenarioConfig;

fn inputs(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz");
    let mut out = Vec::new();
    for (dir, seeds_only) in [("corpus", true), ("regressions", false)] {
        let Ok(entries) = std::fs::read_dir(root.join(dir).join(target)) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if seeds_only && !name.starts_with("seed-") {
                continue;
            }
            out.push((e.path(), std::fs::read(e.path()).expect("read")));
        }
    }
    out.sort();
    out
}

fn each(target: &str, min: usize, body: impl Fn(&[u8])) {
    let all = inputs(target);
    assert!(all.len() >= min, "{target}: {} inputs", all.len());
    for (path, data) in &all {
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| body(data)));
        assert!(r.is_ok(), "{} panicked", path.display());
    }
}

#[test]
fn cloud_inputs() {
    each("cloud", 8, |data| {
        let Some((&which, bytes)) = data.split_first() else {
            return;
        };
        let name = ["f.ply", "f.pcd", "f.xyz", "f.csv"][usize::from(which) % 4];
        if let Ok(c) = rollo_cloud::read::parse_cloud(Path::new(name), bytes) {
            assert!(c.points.iter().flatten().all(|v| v.is_finite()));
        }
    });
    // The seeds are real clouds: each parses, the NaN point dropped.
    for (path, data) in inputs("cloud").iter().filter(|(p, _)| {
        p.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("seed-"))
    }) {
        let name = ["f.ply", "f.pcd", "f.xyz", "f.csv"][usize::from(data[0]) % 4];
        let c = rollo_cloud::read::parse_cloud(Path::new(name), &data[1..])
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(c.points.len(), 4, "{}", path.display());
    }
}

#[test]
fn map_inputs() {
    each("map", 1, |data| {
        if let Ok(m) = rollo_cloud::spline::SplineMap::from_bytes(Path::new("f.rmap"), data) {
            let [x0, x1, y0, y1] = m.extent();
            let _ = m.jet(0.5 * (x0 + x1), 0.5 * (y0 + y1));
            let _ = m.jet(x1 + 1.0, y1 + 1.0);
        }
    });
}

#[test]
fn deployment_inputs() {
    each("deployment", 4, |data| {
        let Ok(text) = std::str::from_utf8(data) else {
            return;
        };
        if let Ok(d) = Deployment::parse(text, "fuzz.toml") {
            d.validate().expect("a parsed deployment validates");
            let again = toml::to_string(&d).expect("serialises");
            let back = Deployment::parse(&again, "round trip").expect("reparses");
            assert_eq!(d, back);
        }
    });
}

#[test]
fn scenario_inputs() {
    each("scenario", 8, |data| {
        let Ok(text) = std::str::from_utf8(data) else {
            return;
        };
        let pairs: Vec<String> = text.lines().take(8).map(str::to_string).collect();
        let base = ScenarioConfig::from_scenario(&Scenario::paper_trajectory());
        if let Ok(cfg) = base.with_overrides(None, &pairs) {
            let _ = cfg.build("fuzz");
        }
    });
}

#[test]
fn message_inputs() {
    each("messages", 9, rollo_interfaces::validate::exercise);
}
