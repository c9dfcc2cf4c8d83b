//! `cargo bench -p rollo-bench --bench soak`: the set at 1 kHz for an hour (`rollo-bench soak`;
//! `ROLLO_SOAK_DURATION` seconds to change it), with resident memory, file
//! descriptors and /dev/shm entries before, during and after, written under
//! `target/rollo-soak/` (`soak.json`, `soak.csv`, the run's report).

use std::process::Command;

fn main() {
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/rollo-soak");
    let duration = std::env::var("ROLLO_SOAK_DURATION").unwrap_or_else(|_| "3600".into());
    let status = Command::new(env!("CARGO_BIN_EXE_rollo-bench"))
        .args(["soak", "--duration", &duration, "--out"])
        .arg(&out)
        .status()
        .expect("running rollo-bench soak");
    assert!(status.success(), "rollo-bench soak failed");
}
