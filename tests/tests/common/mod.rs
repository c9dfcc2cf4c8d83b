//! What the system tests share: running the binary under test.

#![allow(dead_code)]

use std::process::{Command, Output};

pub mod netns;
pub mod node;
pub mod python;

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
