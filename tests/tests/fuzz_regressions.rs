//! The fuzz targets' bodies (`fuzz/fuzz_targets/`) on every seed of their
//! corpus (`fuzz/corpus/TARGET/seed-*`) and every input a fuzzing run
//! found failing (`fuzz/regressions/TARGET/`, kept after the fix): the
//! parsers and checks must give an error or a value, never a panic, with
//! the targets' invariants — in CI, without libFuzzer.

use std::path::{Path, PathBuf};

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
        let _ = rollo_cloud::read::exercise(data);
    });
    // The seeds are real clouds: each parses, the NaN point dropped.
    for (path, data) in inputs("cloud").iter().filter(|(p, _)| {
        p.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("seed-"))
    }) {
        let c = rollo_cloud::read::exercise(data)
            .unwrap_or_else(|| panic!("{} did not parse", path.display()));
        assert_eq!(c.points.len(), 4, "{}", path.display());
    }
}

#[test]
fn map_inputs() {
    each("map", 1, rollo_cloud::spline::SplineMap::exercise);
}

#[test]
fn deployment_inputs() {
    each("deployment", 4, rollo_runtime::config::exercise);
}

#[test]
fn scenario_inputs() {
    each("scenario", 8, rollo_runtime::scenario::exercise);
}

#[test]
fn message_inputs() {
    each("messages", 9, rollo_interfaces::validate::exercise);
}

#[test]
fn survey_inputs() {
    each("survey", 6, |data| {
        let _ = rollo_cloud::survey::exercise(data);
    });
    // The seeds are the readers' fixtures (laspy, GDAL): each parses.
    for (path, data) in inputs("survey").iter().filter(|(p, _)| {
        p.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("seed-"))
    }) {
        let c = rollo_cloud::survey::exercise(data)
            .unwrap_or_else(|| panic!("{} did not parse", path.display()));
        assert!(c.points.len() > 100, "{}", path.display());
    }
}
