//! What the system tests share: running the binary under test.

#![allow(dead_code)]

use std::process::{Command, Output};

pub mod netns;
pub mod node;
pub mod python;
pub mod run;

/// The rollo binary built from this workspace.
pub const ROLLO: &str = env!("CARGO_BIN_EXE_rollo-under-test");

/// Runs rollo with `args` and waits for it.
pub fn rollo(args: &[&str]) -> Output {
    Command::new(ROLLO).args(args).output().expect("run rollo")
}

/// Asserts that the run succeeded (printing both streams if not) and
/// returns its standard output.
pub fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "rollo failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Waits (20 ms steps) until `path` exists, failing the test after
/// `within`: a run folder's `started`, `pids` or `foxglove.addr`, written
/// by a set a test started.
pub fn wait_for_file(path: &std::path::Path, within: std::time::Duration) {
    let t0 = std::time::Instant::now();
    while !path.exists() {
        assert!(
            t0.elapsed() < within,
            "{} never appeared within {within:?}",
            path.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}
