//! The workspace's manifests build no test harness for a target without
//! tests (`test = false`, `doctest = false`: each harness is a second full
//! compile and link of the crate, minutes of CI), and this keeps them
//! honest: a target that says it has no tests has none, so that none is
//! ever skipped unseen. A unit test or a doc example added to such a crate
//! fails here until its manifest line is removed.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn toml_of(path: &Path) -> toml::Table {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.parse()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every `.rs` file under `dir`.
fn sources(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(sources(&p));
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
    out
}

/// Lines of `files` that make a unit test.
fn unit_tests(files: &[PathBuf]) -> Vec<String> {
    let mut out = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(f).unwrap();
        for (i, l) in text.lines().enumerate() {
            let t = l.trim_start();
            if t.starts_with("#[test]") || t.starts_with("#[cfg(test)]") {
                out.push(format!("{}:{}: {t}", f.display(), i + 1));
            }
        }
    }
    out
}

/// Doc-comment code fences of `files` that rustdoc would run (no language,
/// or Rust's).
fn doc_examples(files: &[PathBuf]) -> Vec<String> {
    let mut out = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(f).unwrap();
        let mut open = false;
        for (i, l) in text.lines().enumerate() {
            let t = l.trim_start();
            let Some(doc) = t.strip_prefix("///").or_else(|| t.strip_prefix("//!")) else {
                continue;
            };
            let Some(lang) = doc.trim().strip_prefix("```") else {
                continue;
            };
            if !open {
                let first = lang.split(',').next().unwrap_or("").trim();
                if matches!(
                    first,
                    "" | "rust" | "no_run" | "should_panic" | "compile_fail" | "edition2024"
                ) {
                    out.push(format!("{}:{}: {t}", f.display(), i + 1));
                }
            }
            open = !open;
        }
    }
    out
}

#[test]
fn a_target_without_a_test_harness_has_no_tests() {
    let root = root();
    let ws = toml_of(&root.join("Cargo.toml"));
    let members = ws["workspace"]["members"].as_array().unwrap();
    let mut checked = 0;
    let mut wrong = Vec::new();
    for m in members {
        let dir = root.join(m.as_str().unwrap());
        let manifest = toml_of(&dir.join("Cargo.toml"));
        if let Some(lib) = manifest.get("lib").and_then(|l| l.as_table()) {
            let files = sources(&dir.join("src"));
            if lib.get("test").and_then(|v| v.as_bool()) == Some(false) {
                checked += 1;
                wrong.extend(unit_tests(&files));
            }
            if lib.get("doctest").and_then(|v| v.as_bool()) == Some(false) {
                checked += 1;
                wrong.extend(doc_examples(&files));
            }
        }
        for bin in manifest
            .get("bin")
            .and_then(|b| b.as_array())
            .into_iter()
            .flatten()
        {
            if bin.get("test").and_then(|v| v.as_bool()) == Some(false) {
                checked += 1;
                let path = dir.join(bin["path"].as_str().unwrap());
                wrong.extend(unit_tests(&[path]));
            }
        }
    }
    assert!(
        checked >= 30,
        "only {checked} targets checked: the walk is broken"
    );
    assert!(
        wrong.is_empty(),
        "tests in targets whose manifest says they have none (remove `test = false` / `doctest = false` there):\n{}",
        wrong.join("\n")
    );
}

#[test]
fn the_checks_see_tests_and_examples() {
    let dir = std::env::temp_dir().join(format!("rollo-ws-check-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("a.rs");
    std::fs::write(
        &f,
        "//! ```\n//! let x = 1;\n//! ```\n/// ```text\n/// not code\n/// ```\n#[cfg(test)]\nmod t {}\n",
    )
    .unwrap();
    let files = [f];
    assert_eq!(unit_tests(&files).len(), 1);
    assert_eq!(doc_examples(&files).len(), 1);
    std::fs::remove_dir_all(&dir).unwrap();
}
