//! Node.js with the npm packages Foxglove itself uses to read files and
//! talk to a live server (`tests/foxglove/package.json`, pinned by its
//! `package-lock.json`), installed with `npm ci` on first use into a folder
//! under the build's `target/tmp`, so the README's test command needs no
//! manual `npm install`. Test binaries run in parallel: a file lock makes
//! one of them install while the others wait.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The folder of the checks (`tests/foxglove` in the workspace).
fn source() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("foxglove")
}

/// A folder holding the scripts and their installed packages; `node
/// folder/SCRIPT` runs a script. `None` when this machine has no `node` or
/// `npm` — the only case in which a test may skip, and it says so loudly
/// (`.ci/run` installs Debian's nodejs and npm where they are missing). Any
/// other failure (no network to the npm registry) panics with npm's words.
pub fn foxglove_packages() -> Option<PathBuf> {
    let have = |exe: &str| {
        Command::new(exe)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !have("node") || !have("npm") {
        eprintln!(
            "\n*** SKIPPED: no `node`/`npm` on this machine; this test reads rollo's output with \
             Foxglove's own npm packages (tests/foxglove/package.json), installed on first use ***\n"
        );
        return None;
    }
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("node-foxglove");
    std::fs::create_dir_all(&root).unwrap();
    let lock = std::fs::File::create(root.with_extension("lock")).unwrap();
    lock.lock().expect("locking the npm folder");
    // The scripts and the manifests, fresh from the workspace each time.
    let mut changed = false;
    for entry in std::fs::read_dir(source()).unwrap().flatten() {
        let p = entry.path();
        if p.is_file() {
            let to = root.join(entry.file_name());
            let new = std::fs::read(&p).unwrap();
            if entry.file_name().to_string_lossy().starts_with("package")
                && std::fs::read(&to).ok().as_ref() != Some(&new)
            {
                changed = true;
            }
            std::fs::write(&to, new).unwrap();
        }
    }
    if changed || !root.join("node_modules/@mcap/core").exists() {
        eprintln!(
            "provisioning Foxglove's npm packages (npm ci) into {}",
            root.display()
        );
        let o = Command::new("npm")
            .args(["ci", "--no-audit", "--no-fund", "--loglevel=error"])
            .current_dir(&root)
            .output()
            .expect("running npm");
        assert!(
            o.status.success(),
            "npm ci in {} failed (this test needs Foxglove's packages):\n{}{}",
            root.display(),
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
    }
    Some(root)
}
